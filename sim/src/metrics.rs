//! Interaction metrics: did the explorer touch the target in an episode (the paper's headline
//! measure). They read only [`TaskState`], so a labelled real-robot log could use them too.

use crate::env::TaskState;

/// The released `count.py`'s threshold: the target moved more than this from its start, in the
/// target's own units (metres for blocks and slides, radians for hinges).
pub const RELEASED_THRESHOLD: f32 = 0.05;

/// What counts as interacting with a domain's target.
#[derive(Clone, Debug, PartialEq)]
pub enum InteractionRule {
    /// Any of the named objects moved at least `min_m` from its start position, at any time.
    Moved {
        /// Object names in the task state.
        objects: Vec<String>,
        /// Threshold, metres (paper: 0.05).
        min_m: f32,
    },
    /// A hinged handle travelled at least `min_m` along its arc (radius × |Δangle|), at any time.
    Arc {
        /// Hinge joint name.
        joint: String,
        /// Distance from the hinge axis to the handle, metres.
        radius_m: f32,
        /// Threshold, metres (paper: 0.05).
        min_m: f32,
    },
    /// A slide joint opened at least `min_m` further than its start value, at any time.
    Opened {
        /// Slide joint name.
        joint: String,
        /// Threshold, metres (paper: 0.03).
        min_m: f32,
    },
}

/// Follows one episode and remembers the largest progress towards the rule's threshold.
#[derive(Clone, Debug)]
pub struct InteractionTracker {
    rule: InteractionRule,
    start: TaskState,
    best_m: f32,
    best_raw: f32,
}

impl InteractionTracker {
    /// Starts tracking from the episode's initial state.
    pub fn new(rule: InteractionRule, start: &TaskState) -> Self {
        Self {
            rule,
            start: start.clone(),
            best_m: 0.0,
            best_raw: 0.0,
        }
    }

    /// Takes in the state after a step.
    pub fn observe(&mut self, now: &TaskState) {
        let m = self.progress(now);
        if m > self.best_m {
            self.best_m = m;
        }
        self.best_raw = self.best_raw.max(self.displacement(now));
    }

    /// How far the target has moved at `now` in its own units and in either direction, as the
    /// released `count.py` measures it: |Δθ| in radians for a hinge, |Δq| for a slide.
    fn displacement(&self, now: &TaskState) -> f32 {
        match &self.rule {
            InteractionRule::Moved { .. } => self.progress(now),
            InteractionRule::Arc { joint: j, .. } | InteractionRule::Opened { joint: j, .. } => {
                let (a, b) = (self.start.joint(j), now.joint(j));
                a.zip(b).map_or(0.0, |(a, b)| (b - a).abs())
            }
        }
    }

    /// How far the target has moved at `now` by the rule's measure, metres.
    fn progress(&self, now: &TaskState) -> f32 {
        let joint = |n: &str| {
            let (a, b) = (self.start.joint(n), now.joint(n));
            a.zip(b).map(|(a, b)| b - a).unwrap_or(0.0)
        };
        match &self.rule {
            InteractionRule::Moved { objects, .. } => objects
                .iter()
                .filter_map(|o| Some(dist(self.start.object(o)?, now.object(o)?)))
                .fold(0.0, f32::max),
            InteractionRule::Arc {
                joint: j, radius_m, ..
            } => joint(j).abs() * radius_m,
            InteractionRule::Opened { joint: j, .. } => joint(j),
        }
    }

    /// The largest progress seen so far, metres.
    pub fn best_m(&self) -> f32 {
        self.best_m
    }

    /// Whether the threshold was reached at any time so far.
    pub fn interacted(&self) -> bool {
        let min = match &self.rule {
            InteractionRule::Moved { min_m, .. }
            | InteractionRule::Arc { min_m, .. }
            | InteractionRule::Opened { min_m, .. } => *min_m,
        };
        self.best_m >= min
    }

    /// The released `count.py`'s rule: the target moved more than [`RELEASED_THRESHOLD`] in its
    /// own units at any time so far. Door: 0.05 rad (9 mm of arc, where ours asks 0.05 m);
    /// drawer: 0.05 m either way (ours: 0.03 m open); blocks: the same as ours but strict.
    pub fn moved_released(&self) -> bool {
        self.best_raw > RELEASED_THRESHOLD
    }
}

/// Euclidean distance between two points.
pub(crate) fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}
