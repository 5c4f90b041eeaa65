//! How much of a downstream task's pixel goal cost is the task and how much is the arm.
//!
//! Visual foresight (bee-offline eval foresight, pixel cost) scores a plan by the mean squared
//! pixel distance of its predicted last frame to the goal image, and each goal image shows both
//! the object in its goal state and the gripper at a goal position. This prints, per task, the
//! distance to the goal from the initial frame and from three posed frames:
//! - "task done, arm at start": the goal's joints and objects, the gripper where it starts;
//! - "task barely done, arm at start": the least change that the success predicate accepts;
//! - "arm at goal, task not done": the goal's gripper position, nothing else changed.
//!
//! If moving the arm removes more of the cost than doing the task does, a planner that ranks
//! plans by this cost is pulled towards the arm's goal position rather than towards success.
//!
//! `cargo run --release -p sim --example goal_cost -- --size 32`
//! Options: `--size PX` (default 32, the cpu SV2P preset), `--task NAME` (default: all tasks).

use sim::{DownstreamTask, Env, GripperAt, ScenePose, SimConfig, Success, TabletopEnv};

/// Mean squared distance of two u8 images, on the [0, 1] scale foresight plans with.
fn mse(a: &[u8], b: &[u8]) -> f64 {
    let n = a.len() as f64;
    a.iter()
        .zip(b)
        .map(|(&x, &y)| ((x as f64 - y as f64) / 255.0).powi(2))
        .sum::<f64>()
        / n
}

/// The pose that the success predicate only just accepts, with the gripper at `at`.
fn barely_done(task: &DownstreamTask, start: &sim::TaskState, at: [f64; 3]) -> ScenePose {
    let (mut joints, mut objects) = (Vec::new(), Vec::new());
    match task.success {
        Success::JointGain { joint, min } => joints.push((
            joint.into(),
            (start.joint(joint).unwrap_or(0.0) + min * 1.05) as f64,
        )),
        Success::JointAtLeast { joint, min } => joints.push((joint.into(), (min * 1.05) as f64)),
        Success::ObjectShift {
            object,
            axis,
            min_m,
        } => {
            let mut p = start.object(object).unwrap_or_default().map(f64::from);
            p[axis] += (min_m * 1.05) as f64;
            objects.push((object.to_string(), p));
        }
    }
    ScenePose {
        joints,
        objects,
        gripper: GripperAt::World(at),
        yaw: 0.0,
        opening: 1.0,
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut size, mut only) = (32u32, None::<String>);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--size" => size = val()?.parse()?,
            "--task" => only = Some(val()?),
            _ => return Err(format!("unknown argument {a}; see the file's doc comment").into()),
        }
    }
    let mut cfg = SimConfig::default();
    cfg.image.width = size;
    cfg.image.height = size;
    println!(
        "pixel goal cost (mean squared distance to the goal image, {size}x{size}, [0,1] scale)"
    );
    println!("| task | initial frame | task done, arm at start | task barely done, arm at start | arm at goal, task not done |");
    println!("|---|---:|---:|---:|---:|");
    for task in DownstreamTask::all() {
        if only.as_deref().is_some_and(|n| n != task.name) {
            continue;
        }
        let mut env: TabletopEnv = task.make_env(&cfg)?;
        let first = env.reset(0)?.image;
        let start = env.task_state();
        let arm0 = start.gripper.map(f64::from);
        let goal_pose = task.goal_pose(&start);
        let goal = env.pose(&goal_pose)?.image;
        let arm_goal = env.task_state().gripper.map(f64::from);
        let done = env
            .pose(&ScenePose {
                gripper: GripperAt::World(arm0),
                ..goal_pose.clone()
            })?
            .image;
        let barely = env.pose(&barely_done(&task, &start, arm0))?.image;
        let arm = env
            .pose(&ScenePose {
                joints: Vec::new(),
                objects: Vec::new(),
                gripper: GripperAt::World(arm_goal),
                ..goal_pose
            })?
            .image;
        let d0 = mse(&first, &goal);
        let cell = |img: &[u8]| {
            let d = mse(img, &goal);
            format!("{d:.5} ({:+.0}%)", 100.0 * (d - d0) / d0)
        };
        println!(
            "| {} | {d0:.5} | {} | {} | {} |",
            task.name,
            cell(&done),
            cell(&barely),
            cell(&arm)
        );
    }
    Ok(())
}
