//! Smoke check of the native MuJoCo stack: compile MJCF, step physics, render headless through EGL.

use mujoco_rs::prelude::*;
use sim::Renderer;

use sim::assets::CHECK_SCENE as SCENE;

#[test]
fn renders_a_non_blank_frame_that_follows_the_scene() {
    let model = MjModel::from_xml_string(SCENE).expect("MJCF compiles");
    let mut data = model.make_data();
    let z0 = data.qpos()[2];
    for _ in 0..200 {
        data.step();
    }
    assert!(
        data.qpos()[2] < z0 - 0.1,
        "the box fell under gravity: z {} -> {}",
        z0,
        data.qpos()[2]
    );

    let mut renderer = Renderer::new(&model, "top", 64, 64).expect("headless EGL renderer");
    let before = renderer.render(&mut data).expect("render");
    assert_eq!(before.rgb.len(), 64 * 64 * 3);
    assert!(
        before.distinct_colours() > 8,
        "blank frame: {} colours",
        before.distinct_colours()
    );

    data.mocap_pos_mut()[0] = [0.2, 0.1, 0.05];
    data.forward();
    let after = renderer.render(&mut data).expect("render");
    let changed = before
        .rgb
        .chunks(3)
        .zip(after.rgb.chunks(3))
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        changed > 20,
        "moving the marker changed only {changed} pixels"
    );
}

#[test]
fn unknown_camera_is_a_clear_error() {
    let model = MjModel::from_xml_string(SCENE).unwrap();
    let err = Renderer::new(&model, "nope", 64, 64)
        .err()
        .expect("must fail");
    assert!(err.to_string().contains("no camera named 'nope'"), "{err}");
}
