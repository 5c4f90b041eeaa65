//! Downstream tasks of the paper's visual-foresight evaluation (appendix, "Downstream Task
//! Evaluation"): a goal image and a success predicate per task. "Right"/"left" are image
//! directions, which are world +x/−x for the front camera; "down" in the image is towards the
//! camera, world −y.

use crate::config::SimConfig;
use crate::domains::{GripperAt, ScenePose};
use crate::env::{Env, EnvError, Observation, TaskState};
use crate::tabletop::TabletopEnv;

/// How a trial is judged, from the trial's initial and final task states.
#[derive(Clone, Debug, PartialEq)]
pub enum Success {
    /// The object's coordinate `axis` (0 = x, 1 = y) changed by more than `min_m` in the
    /// direction of `min_m`'s sign (e.g. −0.05 = moved more than 5 cm towards −x).
    ObjectShift {
        /// Object name.
        object: &'static str,
        /// World axis index.
        axis: usize,
        /// Signed threshold, metres.
        min_m: f32,
    },
    /// The joint ended at least `min` (absolute value of the joint, e.g. door angle in rad).
    JointAtLeast {
        /// Joint name.
        joint: &'static str,
        /// Threshold.
        min: f32,
    },
    /// The joint ended at least `min` above its initial value (e.g. drawer opened 3 cm more).
    JointGain {
        /// Joint name.
        joint: &'static str,
        /// Threshold.
        min: f32,
    },
}

impl Success {
    /// Whether a trial that went from `start` to `end` succeeded (missing names: no success).
    pub fn check(&self, start: &TaskState, end: &TaskState) -> bool {
        match *self {
            Success::ObjectShift {
                object,
                axis,
                min_m,
            } => match (start.object(object), end.object(object)) {
                (Some(a), Some(b)) => {
                    let d = b[axis] - a[axis];
                    if min_m >= 0.0 {
                        d > min_m
                    } else {
                        d < min_m
                    }
                }
                _ => false,
            },
            Success::JointAtLeast { joint, min } => end.joint(joint).is_some_and(|v| v >= min),
            Success::JointGain { joint, min } => match (start.joint(joint), end.joint(joint)) {
                (Some(a), Some(b)) => b - a >= min,
                _ => false,
            },
        }
    }
}

/// One downstream task.
#[derive(Clone, Debug)]
pub struct DownstreamTask {
    /// Task name, e.g. `"open-drawer"`.
    pub name: &'static str,
    /// Domain it runs in.
    pub domain: &'static str,
    /// Door distractor count, where the task fixes it.
    pub door_distractors: Option<u32>,
    /// Trial length in control steps (paper: 50 in sim).
    pub horizon: u32,
    /// The success predicate.
    pub success: Success,
    goal: fn(&TaskState) -> ScenePose,
}

impl DownstreamTask {
    /// All tasks: Open Drawer, Blue Block right, Green Block left, Door with 5 distractors,
    /// and Door with 3 distractors (also in the paper's Table 1).
    pub fn all() -> Vec<DownstreamTask> {
        vec![
            DownstreamTask {
                name: "open-drawer",
                domain: "drawer",
                door_distractors: None,
                horizon: 50,
                success: Success::JointGain {
                    joint: "drawer_slide",
                    min: 0.03,
                },
                goal: |_| ScenePose {
                    joints: vec![("drawer_slide".into(), 0.15)],
                    objects: Vec::new(),
                    gripper: GripperAt::Object {
                        name: "drawer_handle".into(),
                        offset: [0.0, 0.0, 0.06],
                    },
                    yaw: 0.0,
                    opening: 1.0,
                },
            },
            DownstreamTask {
                name: "blue-block-right",
                domain: "blocks",
                door_distractors: None,
                horizon: 50,
                success: Success::ObjectShift {
                    object: "block_blue",
                    axis: 0,
                    min_m: 0.05,
                },
                goal: |s| block_goal(s, "block_blue", [0.10, 0.0]),
            },
            DownstreamTask {
                name: "green-block-left",
                domain: "blocks",
                door_distractors: None,
                horizon: 50,
                success: Success::ObjectShift {
                    object: "block_green",
                    axis: 0,
                    min_m: -0.05,
                },
                goal: |s| block_goal(s, "block_green", [-0.10, -0.04]),
            },
            door_task("door-5", 5),
            door_task("door-3", 3),
        ]
    }

    /// The task of that name.
    pub fn by_name(name: &str) -> Result<DownstreamTask, EnvError> {
        Self::all()
            .into_iter()
            .find(|t| t.name == name)
            .ok_or_else(|| {
                let known: Vec<_> = Self::all().iter().map(|t| t.name).collect();
                EnvError::Config(format!(
                    "unknown downstream task '{name}': use one of {}",
                    known.join(", ")
                ))
            })
    }

    /// `base` with what the task fixes (e.g. 5 door distractors).
    pub fn config(&self, base: &SimConfig) -> SimConfig {
        let mut c = base.clone();
        if let Some(n) = self.door_distractors {
            c.door.distractors = n;
        }
        c
    }

    /// Builds the env this task runs in.
    pub fn make_env(&self, base: &SimConfig) -> Result<TabletopEnv, EnvError> {
        TabletopEnv::new(self.domain, &self.config(base))
    }

    /// The goal pose, given the trial's initial task state.
    pub fn goal_pose(&self, start: &TaskState) -> ScenePose {
        (self.goal)(start)
    }
}

impl TabletopEnv {
    /// Renders the task's goal image from the fixed initial state. Afterwards the env sits in
    /// the goal state: call [`Env::reset`] before a trial.
    pub fn goal(&mut self, task: &DownstreamTask) -> Result<Observation, EnvError> {
        if task.domain != self.domain_name() {
            return Err(EnvError::Config(format!(
                "task '{}' runs in the {} domain, not {}: build its env with DownstreamTask::make_env",
                task.name,
                task.domain,
                self.domain_name()
            )));
        }
        self.reset(0)?;
        let start = self.task_state();
        self.pose(&task.goal_pose(&start))
    }
}

/// Goal of a block task: the block moved by `d` (x, y), the gripper over its initial position.
fn block_goal(start: &TaskState, block: &str, d: [f64; 2]) -> ScenePose {
    let p = start.object(block).unwrap_or_default().map(f64::from);
    ScenePose {
        joints: Vec::new(),
        objects: vec![(block.to_string(), [p[0] + d[0], p[1] + d[1], p[2]])],
        gripper: GripperAt::World([p[0], p[1], p[2] + 0.08]),
        yaw: 0.0,
        opening: 1.0,
    }
}

/// Door goal: opened to 0.35 rad, gripper above the handle; success ≥ 0.15 rad at the end.
fn door_task(name: &'static str, distractors: u32) -> DownstreamTask {
    DownstreamTask {
        name,
        domain: "door",
        door_distractors: Some(distractors),
        horizon: 50,
        success: Success::JointAtLeast {
            joint: "door_hinge",
            min: 0.15,
        },
        goal: |_| ScenePose {
            joints: vec![("door_hinge".into(), 0.35)],
            objects: Vec::new(),
            gripper: GripperAt::Object {
                name: "door_handle".into(),
                offset: [0.0, 0.0, 0.05],
            },
            yaw: 0.0,
            opening: 1.0,
        },
    }
}
