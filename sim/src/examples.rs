//! Example-state generators: the sim stand-in for the human's example photos (appendix,
//! "Acquiring human supervision"). Each domain poses its scene into relevant configurations;
//! this module renders K of them and keeps the state that made each one.

use crate::domains::ScenePose;
use crate::env::{Env, EnvError, Observation, TaskState};
use crate::render::Frame;
use crate::rng::SplitMix64;
use crate::tabletop::TabletopEnv;

pub use crate::config::ExampleStyle;

/// One generated example: the rendered observation and the state that produced it.
#[derive(Clone, Debug, PartialEq)]
pub struct ExampleState {
    /// The observation (image, proprio, env state) of the posed scene.
    pub obs: Observation,
    /// Ground truth of the posed scene.
    pub task_state: TaskState,
    /// The pose that was applied.
    pub pose: ScenePose,
}

impl ExampleState {
    /// The image as a [`Frame`] (e.g. to save as PNG); `width`/`height` are the env's image size.
    pub fn frame(&self, width: usize, height: usize) -> Frame {
        Frame {
            width,
            height,
            rgb: self.obs.image.clone(),
        }
    }
}

impl TabletopEnv {
    /// Renders `k` example states drawn from `seed` (same seed, same examples) by the paper's
    /// generator. Poses start from the fixed initial state; afterwards the env sits at the last
    /// example, so call [`Env::reset`] before collecting an episode.
    pub fn example_states(&mut self, k: usize, seed: u64) -> Result<Vec<ExampleState>, EnvError> {
        self.example_states_in(k, seed, ExampleStyle::Paper)
    }

    /// [`Self::example_states`] with the generator of `style`.
    pub fn example_states_in(
        &mut self,
        k: usize,
        seed: u64,
        style: ExampleStyle,
    ) -> Result<Vec<ExampleState>, EnvError> {
        self.reset(0)?;
        let start = self.task_state();
        let mut rng = SplitMix64::new(seed);
        (0..k)
            .map(|_| {
                let pose = self.example_pose(&start, &mut rng, style);
                let obs = self.pose(&pose)?;
                Ok(ExampleState {
                    obs,
                    task_state: self.task_state(),
                    pose,
                })
            })
            .collect()
    }
}
