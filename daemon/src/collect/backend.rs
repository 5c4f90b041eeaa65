//! What a run collects from: a simulated domain or a real robot behind a bridge. The loop only
//! needs the `Env` contract; the sim also measures interaction and can render example states.

use anyhow::{anyhow, Result};
use robot::{PandaEnv, RobotConfig};
use sim::{Env, InteractionTracker, SimConfig, TabletopEnv};

/// The env of a run.
pub enum Backend {
    /// A MuJoCo domain.
    Sim(Box<TabletopEnv>),
    /// A Panda (or the fake bridge) over the bridge protocol.
    Robot(Box<PandaEnv>),
}

impl Backend {
    /// The sim domain `domain`, or the robot when `robot` is set.
    pub fn open(domain: &str, sim: &SimConfig, robot: Option<&RobotConfig>) -> Result<Self> {
        Ok(match robot {
            Some(r) => Backend::Robot(Box::new(PandaEnv::connect(r).map_err(|e| anyhow!("{e}"))?)),
            None => Backend::Sim(Box::new(
                sim::make_env(domain, sim).map_err(|e| anyhow!("{e}"))?,
            )),
        })
    }

    /// The env, whichever it is.
    pub fn env(&mut self) -> &mut dyn Env {
        match self {
            Backend::Sim(e) => e.as_mut(),
            Backend::Robot(e) => e.as_mut(),
        }
    }

    /// An interaction tracker from the current state; `None` on a robot (nothing measures it).
    pub fn tracker(&self) -> Option<InteractionTracker> {
        match self {
            Backend::Sim(e) => Some(e.interaction_tracker()),
            Backend::Robot(_) => None,
        }
    }

    /// Before a plan slower than a control period: a robot stops and reports a fresh
    /// observation; a sim waits for the planner anyway (`None`).
    pub fn hold(&mut self) -> Result<Option<sim::Observation>, sim::EnvError> {
        match self {
            Backend::Sim(_) => Ok(None),
            Backend::Robot(r) => r.hold().map(Some),
        }
    }

    /// At the end of an episode: a robot stops now rather than coasting into its watchdog
    /// while the models train.
    pub fn stop(&mut self) -> Result<(), sim::EnvError> {
        match self {
            Backend::Sim(_) => Ok(()),
            Backend::Robot(r) => r.stop(),
        }
    }

    /// The sim, when this is one (example-state generation).
    pub fn sim(&mut self) -> Option<&mut TabletopEnv> {
        match self {
            Backend::Sim(e) => Some(e.as_mut()),
            Backend::Robot(_) => None,
        }
    }
}
