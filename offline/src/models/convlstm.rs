//! The convolutional LSTM cell of Finn et al. 2016 (`basic_conv_lstm_cell`), which SV2P's
//! generator stacks seven of: one convolution over `[input, h]` gives the four gates, forget
//! bias 1, followed (outside the cell, as in the released code) by layer normalisation.

use super::mixed::Conv2d;
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Hidden and cell state `(h, c)`, each `[B, channels, H, W]`.
pub type LstmState = (Tensor, Tensor);

/// One conv-LSTM layer plus the layer norm applied to its output.
pub struct ConvLstm {
    conv: Conv2d,
    norm: nn::GroupNorm,
    /// Hidden channels.
    pub channels: i64,
}

impl ConvLstm {
    /// A cell taking `cin` input channels, with `channels` hidden channels and a `k`×`k` kernel;
    /// the gate convolution computes in `kind`, the state stays fp32.
    pub fn new(p: nn::Path, cin: i64, channels: i64, k: i64, kind: Kind) -> Self {
        ConvLstm {
            conv: Conv2d::new(
                &p / "gates",
                cin + channels,
                4 * channels,
                k,
                1,
                k / 2,
                kind,
            ),
            // One group over all channels = TF's layer_norm over (H, W, C) with per-channel affine.
            norm: nn::group_norm(&p / "ln", 1, channels, Default::default()),
            channels,
        }
    }

    /// One step: returns the normalised output and the new state (zeros when `state` is None).
    pub fn forward(&self, x: &Tensor, state: Option<&LstmState>) -> (Tensor, LstmState) {
        let s = x.size();
        let zeros = || Tensor::zeros([s[0], self.channels, s[2], s[3]], (x.kind(), x.device()));
        let (h, c) = match state {
            Some((h, c)) => (h.shallow_clone(), c.shallow_clone()),
            None => (zeros(), zeros()),
        };
        let gates = self.conv.forward(&Tensor::cat(&[x, &h], 1));
        let g = gates.chunk(4, 1);
        let (i, j, f, o) = (&g[0], &g[1], &g[2], &g[3]);
        let c = c * (f + 1.0).sigmoid() + i.sigmoid() * j.tanh();
        let h = c.tanh() * o.sigmoid();
        (self.norm.forward(&h), (h, c))
    }
}
