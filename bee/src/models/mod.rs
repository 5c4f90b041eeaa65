//! The networks of BEE and its baselines, each a plain struct with `new(path, ..)` and `forward`.

pub mod discriminator;
pub mod dynamics;
pub mod posterior;
pub mod smm;
pub mod spectral;
pub mod stack;
pub mod vae;

use tch::{Device, Kind, Tensor};

/// `t` in `kind`, without a copy when it already is.
pub fn cast(t: &Tensor, kind: Kind) -> Tensor {
    if t.kind() == kind {
        t.shallow_clone()
    } else {
        t.to_kind(kind)
    }
}

/// Converts `n` HWC u8 RGB images (row-major, concatenated) into an `[n, 3, h, w]` float tensor
/// in [0, 1]. It is a permuted view of the HWC data, so it is channels_last in memory.
pub fn images_to_tensor(bytes: &[u8], n: usize, h: usize, w: usize, device: Device) -> Tensor {
    assert_eq!(
        bytes.len(),
        n * h * w * 3,
        "image buffer size does not match {n}×{h}×{w}×3"
    );
    Tensor::from_slice(bytes)
        .view([n as i64, h as i64, w as i64, 3])
        .permute([0, 3, 1, 2])
        .to_device(device)
        .to_kind(Kind::Float)
        / 255.0
}
