//! Steps and episodes, the unit a writer commits, and their validation against an [`EnvSpec`].

use crate::error::{Error, Result};
use crate::spec::EnvSpec;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use uuid::Uuid;

/// One control step: the observation before the action, the action taken, and its reward.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Step {
    /// Camera image, `height × width × channels` u8, row-major RGB (size from the spec).
    pub image: Vec<u8>,
    /// Proprio state (spec `state_names` order).
    pub state: Vec<f32>,
    /// Environment state (spec `env_state_names`; empty on a real robot).
    pub env_state: Vec<f32>,
    /// Action taken after observing this step (spec `action_names`).
    pub action: Vec<f32>,
    /// Exploration reward of the transition caused by `action`.
    pub reward: f32,
    /// Seconds since the start of the episode.
    pub timestamp: f32,
    /// Extra per-step features, one entry per key the spec declares.
    pub extras: BTreeMap<String, Vec<f32>>,
}

/// Who produced an episode and how; stored in the MCAP metadata and the episodes table.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// Unique id of the episode; committing the same uuid twice stores it once.
    pub uuid: Uuid,
    /// The collection run that produced it.
    pub run_id: String,
    /// Exploration method (e.g. `"bee"`, `"random"`).
    pub method: String,
    /// Domain or robot (e.g. `"drawer"`, `"panda"`).
    pub domain: String,
    /// Task text (LeRobot `task`).
    pub task: String,
    /// Seed of the episode's env reset.
    pub seed: u64,
    /// Index of the episode within its run.
    pub run_episode_index: u64,
    /// Whether the episode interacted with an object; `None` until labelled (real robot).
    pub interaction: Option<bool>,
    /// Why the episode was cut short, if it was.
    pub truncation: Option<String>,
    /// Wall-clock start of the episode, nanoseconds since the Unix epoch (MCAP log times).
    pub start_unix_ns: u64,
    /// The models that chose its actions and scored its rewards; `None` for methods without
    /// models (Random) and for episodes stored before beed recorded it (schema < 1.3).
    #[serde(default)]
    pub policy: Option<PolicyRef>,
}

/// Which model snapshot acted in an episode (`schema::snapshot`): the run that trained it,
/// how many episodes it had been trained on, and its content id.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyRef {
    /// The run whose snapshots hold it (the learner's, or the single-process run itself).
    pub run: String,
    /// Episodes its models had been trained on.
    pub seq: u64,
    /// Its id: the sha256 of its files' `sha256sum` listing.
    pub sha256: String,
}

impl PolicyRef {
    /// The snapshot this names.
    pub fn snapshot(&self) -> crate::SnapshotId {
        crate::SnapshotId {
            seq: self.seq,
            sha256: self.sha256.clone(),
        }
    }
}

/// The observation after an episode's last action (the `s'` of its last transition).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct FinalObservation {
    /// Camera image, `height × width × channels` u8, row-major RGB (size from the spec).
    pub image: Vec<u8>,
    /// Proprio state (spec `state_names` order).
    pub state: Vec<f32>,
    /// Environment state (spec `env_state_names`; empty on a real robot).
    pub env_state: Vec<f32>,
    /// Seconds since the start of the episode (not before the last step's timestamp).
    pub timestamp: f32,
}

/// An episode: its metadata, its steps (length = `steps.len()`) and what the last action led to.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Metadata.
    pub meta: EpisodeMeta,
    /// The steps, in time order.
    pub steps: Vec<Step>,
    /// The observation after the last step's action; `None` only for episodes stored before
    /// beed kept it (schema 1.0), whose last transition has no `s'`.
    pub final_observation: Option<FinalObservation>,
}

impl Episode {
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True when the episode has no steps (never committable).
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Checks that every step fits `spec` and every value is finite.
    pub fn validate(&self, spec: &EnvSpec) -> Result<()> {
        let bad = |problem: String| Error::InvalidEpisode {
            uuid: self.meta.uuid.to_string(),
            problem,
        };
        if self.steps.is_empty() {
            return Err(bad("it has no steps".into()));
        }
        if self.meta.task.trim().is_empty() {
            return Err(bad("its task text is empty".into()));
        }
        let mut last_t = f32::NEG_INFINITY;
        for (i, s) in self.steps.iter().enumerate() {
            check_dims(
                spec,
                &format!("step {i}"),
                &s.image,
                &[
                    ("state", &s.state, spec.state_names.len()),
                    ("env_state", &s.env_state, spec.env_state_names.len()),
                    ("action", &s.action, spec.action_dim()),
                ],
            )
            .map_err(bad)?;
            if !s.reward.is_finite() {
                return Err(bad(format!("step {i}: reward is not finite")));
            }
            if !s.timestamp.is_finite() || s.timestamp < last_t {
                return Err(bad(format!(
                    "step {i}: timestamp {} is not finite or goes backwards",
                    s.timestamp
                )));
            }
            last_t = s.timestamp;
            if s.extras.len() != spec.extras.len() {
                return Err(bad(format!(
                    "step {i}: extras {:?}, the spec declares {:?}",
                    s.extras.keys().collect::<Vec<_>>(),
                    spec.extras.iter().map(|f| &f.key).collect::<Vec<_>>()
                )));
            }
            for f in &spec.extras {
                let v = s.extras.get(&f.key).ok_or_else(|| {
                    bad(format!("step {i}: extra feature {:?} is missing", f.key))
                })?;
                if v.len() != f.names.len() {
                    return Err(bad(format!(
                        "step {i}: extra {:?} has {} values, the spec declares {}",
                        f.key,
                        v.len(),
                        f.names.len()
                    )));
                }
                check_finite(v)
                    .map_err(|j| bad(format!("step {i}: {}[{j}] is not finite", f.key)))?;
            }
        }
        if let Some(o) = &self.final_observation {
            let at = "final observation";
            check_dims(
                spec,
                at,
                &o.image,
                &[
                    ("state", &o.state, spec.state_names.len()),
                    ("env_state", &o.env_state, spec.env_state_names.len()),
                ],
            )
            .map_err(bad)?;
            if !o.timestamp.is_finite() || o.timestamp < last_t {
                return Err(bad(format!(
                    "{at}: timestamp {} is not finite or is before the last step's {last_t}",
                    o.timestamp
                )));
            }
        }
        Ok(())
    }
}

/// Checks an observation's image size and each named vector's length and values against the
/// spec; the message starts with `at` (which step, or the final observation).
fn check_dims(
    spec: &EnvSpec,
    at: &str,
    image: &[u8],
    dims: &[(&str, &Vec<f32>, usize)],
) -> std::result::Result<(), String> {
    if image.len() != spec.image_len() {
        return Err(format!(
            "{at}: image has {} bytes, the spec's {}x{}x{} needs {}",
            image.len(),
            spec.image.height,
            spec.image.width,
            spec.image.channels,
            spec.image_len()
        ));
    }
    for &(name, v, n) in dims {
        if v.len() != n {
            return Err(format!(
                "{at}: {name} has {} values, the spec declares {n}",
                v.len()
            ));
        }
        check_finite(v).map_err(|j| format!("{at}: {name}[{j}] is not finite"))?;
    }
    Ok(())
}

fn check_finite(v: &[f32]) -> std::result::Result<(), usize> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(j) => Err(j),
        None => Ok(()),
    }
}

/// Checks that a spec can describe a dataset.
pub(crate) fn validate_spec(spec: &EnvSpec) -> Result<()> {
    let bad = |s: String| Err(Error::InvalidSpec(s));
    if spec.fps == 0 {
        return bad("fps is 0".into());
    }
    if spec.image.height == 0 || spec.image.width == 0 || spec.image.channels != 3 {
        return bad(format!(
            "image {:?}: needs a non-empty RGB (3-channel) image",
            spec.image
        ));
    }
    if spec.action_names.is_empty()
        || spec.action_low.len() != spec.action_dim()
        || spec.action_high.len() != spec.action_dim()
    {
        return bad(format!(
            "action space: {} names, {} low bounds, {} high bounds",
            spec.action_names.len(),
            spec.action_low.len(),
            spec.action_high.len()
        ));
    }
    let reserved = [
        "observation.image",
        "observation.state",
        "observation.environment_state",
        "action",
        "next.reward",
        "next.done",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    ];
    let mut seen = std::collections::BTreeSet::new();
    for f in &spec.extras {
        if reserved.contains(&f.key.as_str()) || !seen.insert(&f.key) || f.key.is_empty() {
            return bad(format!(
                "extra feature key {:?} is empty, reserved or repeated",
                f.key
            ));
        }
        if f.names.is_empty() {
            return bad(format!("extra feature {:?} has no dimensions", f.key));
        }
    }
    Ok(())
}
