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
