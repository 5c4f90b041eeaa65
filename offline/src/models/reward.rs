//! The reward classifier: a small conv net on 64×64 frames giving the logit of "the task is
//! solved in this frame". Convs (32,4,2) (64,4,2) (64,4,2) (128,4,2) → 4×4×128 → FC 128 → 1.

use super::mixed::Conv2d;
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Frame side the classifier takes (other sizes are resized before it).
pub const REWARD_IMAGE: i64 = 64;

/// The classifier's networks.
pub struct RewardNet {
    convs: Vec<Conv2d>,
    fc1: nn::Linear,
    fc2: nn::Linear,
}

impl RewardNet {
    /// Builds the classifier under `p`, computing in fp32.
    pub fn new(p: &nn::Path) -> Self {
        Self::with_kind(p, Kind::Float)
    }

    /// Builds the classifier under `p`, its convolutions computing in `kind` (`Float` or
    /// `BFloat16`; see [`super::mixed`]); the weights are fp32 either way.
    pub fn with_kind(p: &nn::Path, kind: Kind) -> Self {
        let mut convs = Vec::new();
        let mut cin = 3;
        for (i, cout) in [32, 64, 64, 128].into_iter().enumerate() {
            convs.push(Conv2d::new(
                p / format!("conv{i}"),
                cin,
                cout,
                4,
                2,
                1,
                kind,
            ));
            cin = cout;
        }
        RewardNet {
            convs,
            fc1: nn::linear(p / "fc1", 128 * 4 * 4, 128, Default::default()),
            fc2: nn::linear(p / "fc2", 128, 1, Default::default()),
        }
    }

    /// Frames `[N,3,64,64]` in [0, 1] → success logits `[N]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let n = x.size()[0];
        let mut h = x * 2.0 - 1.0;
        for c in &self.convs {
            h = c.forward(&h).leaky_relu();
        }
        let h = self.fc1.forward(&h.view([n, -1])).relu();
        self.fc2.forward(&h).view([n])
    }
}
