//! CDNA (Finn et al. 2016): from the bottleneck features, predict `masks` normalised `k`×`k`
//! kernels per sample, convolve the previous frame with each, and composite the transformed
//! frames (and the unchanged previous frame, the background) with softmax masks.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// The kernels' floor before normalisation (the released code's `RELU_SHIFT`).
const RELU_SHIFT: f64 = 1e-12;

/// The CDNA head: a fully connected layer from the flattened bottleneck to the kernels.
pub struct Cdna {
    fc: nn::Linear,
    /// Number of transformations (paper: 10).
    pub masks: i64,
    /// Kernel side (paper: 5).
    pub kernel: i64,
}

impl Cdna {
    /// A head reading `features` bottleneck values per sample.
    pub fn new(p: nn::Path, features: i64, masks: i64, kernel: i64) -> Self {
        Cdna {
            fc: nn::linear(
                &p / "fc",
                features,
                masks * kernel * kernel,
                Default::default(),
            ),
            masks,
            kernel,
        }
    }

    /// The kernels for a bottleneck (alias of [`Self::kernels`]).
    pub fn forward(&self, bottleneck: &Tensor) -> Tensor {
        self.kernels(bottleneck)
    }

    /// Kernels `[B, masks, k, k]`, each non-negative and summing to 1.
    pub fn kernels(&self, bottleneck: &Tensor) -> Tensor {
        let b = bottleneck.size()[0];
        let k = self.fc.forward(&bottleneck.view([b, -1]));
        let k = (k - RELU_SHIFT).relu() + RELU_SHIFT;
        let k = k.view([b, self.masks, self.kernel * self.kernel]);
        let k = &k / k.sum_dim_intlist([2i64].as_slice(), true, Kind::Float);
        k.view([b, self.masks, self.kernel, self.kernel])
    }

    /// Applies each sample's kernels to its frame: `[B,C,H,W]` → `[B, masks, C, H, W]`.
    pub fn transform(&self, image: &Tensor, kernels: &Tensor) -> Tensor {
        let s = image.size();
        let (b, c, h, w) = (s[0], s[1], s[2], s[3]);
        // Channels become the batch and samples the groups, so one grouped convolution applies
        // sample b's kernels to sample b's frame only.
        let x = image.transpose(0, 1); // [C, B, H, W]
        let wgt = kernels.reshape([b * self.masks, 1, self.kernel, self.kernel]);
        let pad = self.kernel / 2;
        let y = x.conv2d(&wgt, None::<Tensor>, [1, 1], [pad, pad], [1, 1], b); // [C, B*M, H, W]
        y.view([c, b, self.masks, h, w]).permute([1, 2, 0, 3, 4])
    }

    /// Composites the previous frame (mask 0) and its transforms with `mask_logits`
    /// `[B, masks+1, H, W]`: softmax over the masks, then a weighted sum.
    pub fn composite(&self, image: &Tensor, transformed: &Tensor, mask_logits: &Tensor) -> Tensor {
        let m = mask_logits.softmax(1, Kind::Float).unsqueeze(2); // [B, M+1, 1, H, W]
        let all = Tensor::cat(&[image.unsqueeze(1), transformed.shallow_clone()], 1);
        (all * m).sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
    }

    /// [`Self::transform`] then [`Self::composite`] in one pass, exactly equal by linearity:
    /// the masks weight the kernels into one kernel per pixel, applied to the frame's patches
    /// (several times faster on the CPU than transforming the frame ten times).
    pub fn apply(&self, image: &Tensor, kernels: &Tensor, mask_logits: &Tensor) -> Tensor {
        let s = image.size();
        let (b, c, h, w) = (s[0], s[1], s[2], s[3]);
        let kk = self.kernel * self.kernel;
        let m = mask_logits
            .softmax(1, Kind::Float)
            .view([b, self.masks + 1, h * w]);
        let per_pixel = kernels
            .view([b, self.masks, kk])
            .transpose(1, 2)
            .matmul(&m.narrow(1, 1, self.masks)); // [B, k², HW]
        let pad = self.kernel / 2;
        let padded = image.constant_pad_nd([pad, pad, pad, pad]);
        // Σ over kernel taps of (frame shifted by the tap) × (that tap's per-pixel weight):
        // k² fused multiply-adds on [B,C,H,W], never materialising the patches.
        let per_pixel = per_pixel.view([b, kk, 1, h, w]);
        let mut out: Tensor = image * m.narrow(1, 0, 1).view([b, 1, h, w]);
        for dy in 0..self.kernel {
            for dx in 0..self.kernel {
                let tap = per_pixel.select(1, dy * self.kernel + dx);
                let shifted = padded.narrow(2, dy, h).narrow(3, dx, w);
                out = out.addcmul(&shifted, &tap);
            }
        }
        let _ = c;
        out
    }
}
