//! Door and drawer on real MuJoCo: a scripted policy opens the drawer and swings the door,
//! which fires the interaction metrics and the downstream success predicates.

mod common;
use common::{drive, env};
use sim::{DownstreamTask, Env};

#[test]
fn hooking_the_handle_pulls_the_drawer_open() {
    let mut e = env("drawer");
    let start = e.task_state();
    let mut tracker = e.interaction_tracker();
    let h = start.object("drawer_handle").unwrap();
    let slide0 = start.joint("drawer_slide").unwrap();
    assert!(
        (slide0 - 0.05).abs() < 1e-4,
        "drawer starts 5 cm open, got {slide0}"
    );
    // Between the handle bar and the drawer front, fingers closed so they clear the handle posts.
    let gap_y = h[1] + 0.0265;
    drive(&mut e, &[[h[0], gap_y, 0.15], [h[0], gap_y, 0.04]], 1.0, 12).unwrap();
    for _ in 0..20 {
        let a = common::towards(&e, [h[0], gap_y - 0.1, 0.04], 1.0);
        e.step_physics(&a).unwrap();
        tracker.observe(&e.task_state());
    }
    let end = e.task_state();
    let opened = end.joint("drawer_slide").unwrap() - slide0;
    assert!(opened >= 0.03, "drawer opened only {opened:.3} m");
    assert!(tracker.interacted());
    // count.py's rule asks 5 cm of travel; this push gives it only when the drawer went that far.
    assert_eq!(
        tracker.moved_released(),
        opened > 0.05,
        "opened {opened:.3} m"
    );
    let task = DownstreamTask::by_name("open-drawer").unwrap();
    assert!(task.success.check(&start, &end));
    assert!(!task.success.check(&start, &start));
}

#[test]
fn pushing_the_panel_swings_the_door() {
    for task in ["door-5", "door-3"] {
        let task = DownstreamTask::by_name(task).unwrap();
        let mut e = task.make_env(&Default::default()).unwrap();
        e.reset(0).unwrap();
        let start = e.task_state();
        let mut tracker = e.interaction_tracker();
        assert!(!task.success.check(&start, &start));
        let h = start.object("door_handle").unwrap();
        // Push the panel halfway between the hinge and the handle, clear of the handle.
        let (x, y) = (h[0] - 0.08, h[1] + 0.0);
        drive(&mut e, &[[x, y - 0.04, 0.12], [x, y - 0.04, 0.06]], 1.0, 10).unwrap();
        for _ in 0..15 {
            let a = common::towards(&e, [x, y + 0.15, 0.06], 1.0);
            e.step_physics(&a).unwrap();
            tracker.observe(&e.task_state());
        }
        let end = e.task_state();
        let angle = end.joint("door_hinge").unwrap();
        assert!(
            tracker.interacted(),
            "{}: handle moved {:.3} m along its arc (angle {angle:.3})",
            task.name,
            tracker.best_m()
        );
        // 5 cm of arc is 0.28 rad, well past count.py's 0.05 rad.
        assert!(tracker.moved_released(), "{}: {angle:.3} rad", task.name);
        assert!(
            task.success.check(&start, &end),
            "{}: door at {angle:.3} rad",
            task.name
        );
    }
}

#[test]
fn random_motion_far_from_the_door_does_not_count() {
    let mut e = env("door");
    let mut tracker = e.interaction_tracker();
    drive(&mut e, &[[0.0, -0.2, 0.15]], 1.0, 10).unwrap();
    let mut rng = sim::rng::SplitMix64::new(3);
    for _ in 0..40 {
        let a: Vec<f32> = (0..5).map(|_| rng.range(-0.2, 0.2) as f32).collect();
        e.step_physics(&a).unwrap();
        tracker.observe(&e.task_state());
    }
    assert!(!tracker.interacted(), "{:.3}", tracker.best_m());
}
