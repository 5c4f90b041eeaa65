//! The blocks domain on real MuJoCo: pushing the target counts as interaction, jitter far away
//! does not, the downstream block tasks succeed on a scripted push and not at the start.

mod common;
use common::{drive, env};
use sim::{DownstreamTask, Env};

#[test]
fn pushing_the_target_block_is_an_interaction() {
    let mut e = env("blocks");
    let mut tracker = e.interaction_tracker();
    let p = e.task_state().object("block_pink").unwrap();
    let z = 0.02;
    drive(
        &mut e,
        &[[p[0] - 0.07, p[1], 0.1], [p[0] - 0.07, p[1], z]],
        -1.0,
        12,
    )
    .unwrap();
    for _ in 0..15 {
        let a = common::towards(&e, [p[0] + 0.09, p[1], z], -1.0);
        e.step_physics(&a).unwrap();
        tracker.observe(&e.task_state());
    }
    let q = e.task_state().object("block_pink").unwrap();
    assert!(
        tracker.interacted(),
        "pink moved only {:.3} m: {p:?} -> {q:?}",
        tracker.best_m()
    );
    assert!(q[0] - p[0] > 0.05, "the block went right: {p:?} -> {q:?}");
}

#[test]
fn jitter_far_from_the_blocks_is_not_an_interaction() {
    let mut e = env("blocks");
    let mut tracker = e.interaction_tracker();
    let mut rng = sim::rng::SplitMix64::new(7);
    drive(&mut e, &[[0.0, -0.18, 0.15]], 1.0, 10).unwrap();
    for _ in 0..50 {
        let a: Vec<f32> = (0..5).map(|_| rng.range(-0.3, 0.3) as f32).collect();
        e.step_physics(&a).unwrap();
        tracker.observe(&e.task_state());
    }
    assert!(!tracker.interacted(), "moved {:.3} m", tracker.best_m());
    assert!(
        tracker.best_m() < 0.005,
        "blocks should be still: {:.4} m",
        tracker.best_m()
    );
}

#[test]
fn block_downstream_tasks_succeed_on_a_scripted_push_only() {
    for (task, dx) in [("blue-block-right", 1.0f32), ("green-block-left", -1.0)] {
        let task = DownstreamTask::by_name(task).unwrap();
        let mut e = task.make_env(&Default::default()).unwrap();
        let goal = e.goal(&task).unwrap();
        e.reset(0).unwrap();
        let start = e.task_state();
        assert!(
            !task.success.check(&start, &start),
            "{} at its initial state",
            task.name
        );
        let obs0 = e.reset(0).unwrap();
        assert!(
            common::changed_pixels(&goal.image, &obs0.image) > 20,
            "{}: goal image equals start",
            task.name
        );
        let object = match task.success {
            sim::Success::ObjectShift { object, .. } => object,
            _ => unreachable!(),
        };
        let p = start.object(object).unwrap();
        let z = 0.02;
        drive(
            &mut e,
            &[
                [p[0] - dx * 0.07, p[1], 0.1],
                [p[0] - dx * 0.07, p[1], z],
                [p[0] + dx * 0.1, p[1], z],
            ],
            -1.0,
            12,
        )
        .unwrap();
        let end = e.task_state();
        assert!(
            task.success.check(&start, &end),
            "{}: {:?} -> {:?}",
            task.name,
            p,
            end.object(object)
        );
    }
}
