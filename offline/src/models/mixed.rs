//! Convolution layers that compute in a chosen precision over fp32 master weights.
//!
//! In bf16 the input and a differentiable cast of the weights go to bfloat16 for the
//! convolution itself (oneDNN; AMX where the CPU has it), and the output comes back as fp32, so
//! layer norms, LSTM gates, CDNA compositing, losses and the optimizer stay fp32. That is what
//! `torch.autocast("cpu", dtype=torch.bfloat16)` does for these ops. Variable names and
//! initialisation are those of tch's `nn` layers, so a checkpoint is the same in either
//! precision and loads into either.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

fn bf16(kind: Kind) -> bool {
    kind == Kind::BFloat16
}

/// A 2-D convolution (groups 1, dilation 1) computing in `kind`.
#[derive(Debug)]
pub struct Conv2d {
    inner: nn::Conv2D,
    stride: i64,
    padding: i64,
    kind: Kind,
}

impl Conv2d {
    /// `k`×`k` kernel, `cin` → `cout` channels, with tch's default initialisation.
    pub fn new(
        p: nn::Path,
        cin: i64,
        cout: i64,
        k: i64,
        stride: i64,
        padding: i64,
        kind: Kind,
    ) -> Self {
        let cfg = nn::ConvConfig {
            stride,
            padding,
            ..Default::default()
        };
        Conv2d {
            inner: nn::conv2d(p, cin, cout, k, cfg),
            stride,
            padding,
            kind,
        }
    }
}

impl Module for Conv2d {
    fn forward(&self, x: &Tensor) -> Tensor {
        if !bf16(self.kind) {
            return self.inner.forward(x);
        }
        let k = self.kind;
        x.to_kind(k)
            .conv2d(
                &self.inner.ws.to_kind(k),
                self.inner.bs.as_ref().map(|b| b.to_kind(k)),
                [self.stride; 2],
                [self.padding; 2],
                [1, 1],
                1,
            )
            .to_kind(Kind::Float)
    }
}

/// A 3×3, stride-2 transposed convolution that doubles the map's side (padding 1, output
/// padding 1), computing in `kind`.
#[derive(Debug)]
pub struct Upsample {
    inner: nn::ConvTranspose2D,
    kind: Kind,
}

impl Upsample {
    /// `cin` → `cout` channels, with tch's default initialisation.
    pub fn new(p: nn::Path, cin: i64, cout: i64, kind: Kind) -> Self {
        let cfg = nn::ConvTransposeConfig {
            stride: 2,
            padding: 1,
            output_padding: 1,
            ..Default::default()
        };
        Upsample {
            inner: nn::conv_transpose2d(p, cin, cout, 3, cfg),
            kind,
        }
    }
}

impl Module for Upsample {
    fn forward(&self, x: &Tensor) -> Tensor {
        if !bf16(self.kind) {
            return self.inner.forward(x);
        }
        let k = self.kind;
        x.to_kind(k)
            .conv_transpose2d(
                &self.inner.ws.to_kind(k),
                self.inner.bs.as_ref().map(|b| b.to_kind(k)),
                [2, 2],
                [1, 1],
                [1, 1],
                1,
                [1, 1],
            )
            .to_kind(Kind::Float)
    }
}
