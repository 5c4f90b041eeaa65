//! Image augmentation used by every model update: pad by edge replication, random crop back.

use tch::{Kind, Tensor};

/// Pads `[N,C,H,W]` frames by `pad` pixels replicating the edges, then crops each frame back to
/// `H×W` at an independent random offset (the paper's crop augmentation, pad 4).
pub fn random_crop(x: &Tensor, pad: i64) -> Tensor {
    if pad == 0 {
        return x.shallow_clone();
    }
    let size = x.size();
    let (n, h, w) = (size[0], size[2], size[3]);
    let padded = x.replication_pad2d([pad, pad, pad, pad]);
    // One gather per frame: build per-frame row/column index grids.
    let dev = x.device();
    let oy = Tensor::randint(2 * pad + 1, [n], (Kind::Int64, dev));
    let ox = Tensor::randint(2 * pad + 1, [n], (Kind::Int64, dev));
    let rows = Tensor::arange(h, (Kind::Int64, dev)).unsqueeze(0) + oy.unsqueeze(1); // [N,H]
    let cols = Tensor::arange(w, (Kind::Int64, dev)).unsqueeze(0) + ox.unsqueeze(1); // [N,W]
    let c = size[1];
    let wp = w + 2 * pad;
    let rows = rows.view([n, 1, h, 1]).expand([n, c, h, wp], false);
    let picked_rows = padded.gather(2, &rows, false); // [N,C,H,Wp]
    let cols = cols.view([n, 1, 1, w]).expand([n, c, h, w], false);
    picked_rows.gather(3, &cols, false)
}

/// The same augmentation on `n` HWC u8 frames of `h × w`, before they become tensors: each
/// output pixel is the source pixel at the frame's offset, clamped to the edge (which is what
/// edge replication then cropping picks). The offsets are the same libtorch draws as
/// [`random_crop`]'s (all row offsets, then all column offsets), so the two agree pixel for pixel.
/// Cropping bytes keeps the frames channels_last all the way into the encoder.
pub fn random_crop_bytes(frames: &[u8], n: usize, h: usize, w: usize, pad: i64) -> Vec<u8> {
    assert_eq!(frames.len(), n * h * w * 3, "frames are not {n}×{h}×{w}×3");
    if pad == 0 || n == 0 {
        return frames.to_vec();
    }
    let (oy, ox) = (draw_offsets(2 * pad + 1, n), draw_offsets(2 * pad + 1, n));
    crop_bytes_at(frames, n, h, w, pad, |i| (oy[i], ox[i]))
}

/// The released code's crop (`utils/utils.py::pix_augment`): one offset for all `n` frames,
/// each axis uniform in 0..2·pad (its `randint(0, 72 − 64)`), drawn by libtorch's generator.
pub fn random_crop_bytes_per_batch(
    frames: &[u8],
    n: usize,
    h: usize,
    w: usize,
    pad: i64,
) -> Vec<u8> {
    assert_eq!(frames.len(), n * h * w * 3, "frames are not {n}×{h}×{w}×3");
    if pad == 0 || n == 0 {
        return frames.to_vec();
    }
    let o = draw_offsets(2 * pad, 2);
    crop_bytes_at(frames, n, h, w, pad, |_| (o[0], o[1]))
}

/// `n` offsets uniform in 0..`high` from libtorch's generator.
fn draw_offsets(high: i64, n: usize) -> Vec<i64> {
    Vec::<i64>::try_from(Tensor::randint(
        high,
        [n as i64],
        (Kind::Int64, tch::Device::Cpu),
    ))
    .expect("int64 offsets")
}

/// Crops frame `i` of `n` at offset `offset(i)` = (row, column) into the edge-padded frame.
fn crop_bytes_at(
    frames: &[u8],
    n: usize,
    h: usize,
    w: usize,
    pad: i64,
    offset: impl Fn(usize) -> (i64, i64),
) -> Vec<u8> {
    let shift =
        |v: usize, off: i64, len: usize| (v as i64 + off - pad).clamp(0, len as i64 - 1) as usize;
    let fl = h * w * 3;
    let mut out = vec![0u8; frames.len()];
    for i in 0..n {
        let (oy, ox) = offset(i);
        let (src, dst) = (
            &frames[i * fl..(i + 1) * fl],
            &mut out[i * fl..(i + 1) * fl],
        );
        for y in 0..h {
            let sy = shift(y, oy, h);
            let (srow, drow) = (
                &src[sy * w * 3..(sy + 1) * w * 3],
                &mut dst[y * w * 3..(y + 1) * w * 3],
            );
            for x in 0..w {
                let sx = shift(x, ox, w);
                drow[x * 3..x * 3 + 3].copy_from_slice(&srow[sx * 3..sx * 3 + 3]);
            }
        }
    }
    out
}

/// `n` mixup coefficients `λ ~ Beta(α, α)`.
pub fn mixup_lambda(n: i64, alpha: f64, device: tch::Device) -> Tensor {
    if (alpha - 1.0).abs() < 1e-12 {
        return Tensor::rand([n], (Kind::Float, device));
    }
    let a = Tensor::full([n], alpha, (Kind::Float, device));
    let g1 = a.internal_standard_gamma();
    let g2 = a.internal_standard_gamma();
    &g1 / (&g1 + &g2)
}
