//! `example_style = "released"`: the released code's example generator where it differs from the
//! paper's text (blocks: the target moved; drawer: opened 5–14 cm), on real MuJoCo.

use sim::examples::ExampleStyle;
use sim::{Env, SimConfig};

fn dist_xy(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn released_block_examples_show_the_target_moved() {
    let mut e = sim::make_env("blocks", &SimConfig::default()).unwrap();
    let start = {
        e.reset(0).unwrap();
        e.task_state()
    };
    let k = 30;
    let released = e.example_states_in(k, 3, ExampleStyle::Released).unwrap();
    let paper = e.example_states_in(k, 3, ExampleStyle::Paper).unwrap();
    let p0 = start.object("block_pink").unwrap();
    let moved = released
        .iter()
        .filter(|x| dist_xy(x.task_state.object("block_pink").unwrap(), p0) > 0.05)
        .count();
    assert!(
        moved * 10 >= k * 8,
        "target > 5 cm from its start in {moved}/{k} images"
    );
    for x in &released {
        let ts = &x.task_state;
        let t = ts.object("block_pink").unwrap();
        assert!(t[0].abs() <= 0.23 && t[1].abs() <= 0.23, "target at {t:?}");
        // The gripper hovers over the moved target, at or above its start height.
        assert!(
            dist_xy(ts.gripper, t) <= 0.035,
            "gripper {:?} vs target {t:?}",
            ts.gripper
        );
        assert!(ts.gripper[2] >= 0.095, "gripper height {}", ts.gripper[2]);
        for other in ["block_green", "block_blue"] {
            let d = dist_xy(ts.object(other).unwrap(), start.object(other).unwrap());
            assert!(d <= 0.03, "{other} moved {d} m");
        }
    }
    for x in &paper {
        let d = dist_xy(x.task_state.object("block_pink").unwrap(), p0);
        assert!(
            d < 0.005,
            "paper examples leave the target at its start ({d} m)"
        );
    }
}

#[test]
fn released_drawer_examples_open_5_to_14_cm() {
    let mut e = sim::make_env("drawer", &SimConfig::default()).unwrap();
    let mut slide = |style| {
        e.example_states_in(40, 2, style)
            .unwrap()
            .iter()
            .map(|x| x.task_state.joint("drawer_slide").unwrap())
            .collect::<Vec<_>>()
    };
    let released = slide(ExampleStyle::Released);
    assert!(
        released.iter().all(|s| (0.0499..=0.1401).contains(s)),
        "{released:?}"
    );
    let paper = slide(ExampleStyle::Paper);
    assert!(
        paper.iter().any(|s| *s < 0.05),
        "the paper's range starts at 0: {paper:?}"
    );
}

#[test]
fn door_examples_are_the_same_in_both_styles() {
    let mut e = sim::make_env("door", &SimConfig::default()).unwrap();
    let a = e.example_states_in(5, 4, ExampleStyle::Released).unwrap();
    let b = e.example_states_in(5, 4, ExampleStyle::Paper).unwrap();
    assert_eq!(a, b);
}
