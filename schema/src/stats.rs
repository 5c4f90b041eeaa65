//! Feature statistics (LeRobot `meta/stats.json` and the per-episode `stats/…` columns):
//! min, max, mean, std, count and quantiles, per dimension (images: per channel, 0..1 scale).

use serde_json::{json, Value};

/// Names of the quantiles LeRobot records, with their probabilities.
pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Statistics of one feature over some frames, one value per dimension.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureStats {
    /// Minimum.
    pub min: Vec<f64>,
    /// Maximum.
    pub max: Vec<f64>,
    /// Mean.
    pub mean: Vec<f64>,
    /// Population standard deviation.
    pub std: Vec<f64>,
    /// Frames counted.
    pub count: u64,
    /// Quantiles, in [`QUANTILES`] order.
    pub q: [Vec<f64>; 5],
}

fn quantile_sorted(x: &[f64], p: f64) -> f64 {
    let pos = p * (x.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    x[lo] + (x[hi] - x[lo]) * (pos - lo as f64)
}

impl FeatureStats {
    /// Stats of `frames` rows of `dim` values each (`values.len() == frames * dim`), frames ≥ 1.
    pub fn of_vectors(values: &[f64], dim: usize) -> Self {
        let n = values.len() / dim.max(1);
        let mut s = Self::empty(dim, n as u64);
        let mut col = Vec::with_capacity(n);
        for d in 0..dim {
            col.clear();
            col.extend((0..n).map(|i| values[i * dim + d]));
            let mean = col.iter().sum::<f64>() / n as f64;
            let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
            col.sort_by(|a, b| a.total_cmp(b));
            s.min[d] = col[0];
            s.max[d] = col[n - 1];
            s.mean[d] = mean;
            s.std[d] = var.sqrt();
            for (k, (_, p)) in QUANTILES.iter().enumerate() {
                s.q[k][d] = quantile_sorted(&col, *p);
            }
        }
        s
    }

    /// Per-channel stats of RGB8 images (`pixels.len() == frames * h * w * 3`), on a 0..1 scale.
    pub fn of_images(pixels: &[u8], frames: u64) -> Self {
        let mut hist = [[0u64; 256]; 3];
        for px in pixels.chunks_exact(3) {
            hist[0][px[0] as usize] += 1;
            hist[1][px[1] as usize] += 1;
            hist[2][px[2] as usize] += 1;
        }
        let mut s = Self::empty(3, frames);
        for (c, h) in hist.iter().enumerate() {
            let n: u64 = h.iter().sum();
            let mean = h
                .iter()
                .enumerate()
                .map(|(v, k)| v as f64 * *k as f64)
                .sum::<f64>()
                / n as f64;
            let var = h
                .iter()
                .enumerate()
                .map(|(v, k)| (v as f64 - mean).powi(2) * *k as f64)
                .sum::<f64>()
                / n as f64;
            let at = |i: u64| {
                let mut acc = 0;
                for (v, k) in h.iter().enumerate() {
                    acc += k;
                    if acc > i {
                        return v as f64;
                    }
                }
                255.0
            };
            s.min[c] = at(0) / 255.0;
            s.max[c] = at(n - 1) / 255.0;
            s.mean[c] = mean / 255.0;
            s.std[c] = var.sqrt() / 255.0;
            for (k, (_, p)) in QUANTILES.iter().enumerate() {
                let pos = p * (n - 1) as f64;
                let (lo, hi) = (at(pos.floor() as u64), at(pos.ceil() as u64));
                s.q[k][c] = (lo + (hi - lo) * (pos - pos.floor())) / 255.0;
            }
        }
        s
    }

    fn empty(dim: usize, count: u64) -> Self {
        let z = vec![0.0; dim];
        FeatureStats {
            min: z.clone(),
            max: z.clone(),
            mean: z.clone(),
            std: z.clone(),
            count,
            q: [z.clone(), z.clone(), z.clone(), z.clone(), z],
        }
    }

    /// Combines per-episode stats the way LeRobot's `aggregate_stats` does: exact count, min,
    /// max, mean and std; quantiles as the count-weighted mean of the parts' quantiles.
    pub fn aggregate(parts: &[&FeatureStats]) -> Option<Self> {
        let first = parts.first()?;
        let dim = first.mean.len();
        let total: u64 = parts.iter().map(|p| p.count).sum();
        let mut s = Self::empty(dim, total);
        for d in 0..dim {
            let w = |p: &FeatureStats| p.count as f64 / total as f64;
            let mean: f64 = parts.iter().map(|p| p.mean[d] * w(p)).sum();
            let var: f64 = parts
                .iter()
                .map(|p| (p.std[d].powi(2) + (p.mean[d] - mean).powi(2)) * w(p))
                .sum();
            s.mean[d] = mean;
            s.std[d] = var.sqrt();
            s.min[d] = parts.iter().map(|p| p.min[d]).fold(f64::INFINITY, f64::min);
            s.max[d] = parts
                .iter()
                .map(|p| p.max[d])
                .fold(f64::NEG_INFINITY, f64::max);
            for k in 0..5 {
                s.q[k][d] = parts.iter().map(|p| p.q[k][d] * w(p)).sum();
            }
        }
        Some(s)
    }

    /// The `stats.json` entry; images get LeRobot's `(3, 1, 1)` nesting.
    pub fn to_json(&self, image: bool) -> Value {
        let v = |x: &Vec<f64>| -> Value {
            if image {
                json!(x.iter().map(|c| json!([[c]])).collect::<Vec<_>>())
            } else {
                json!(x)
            }
        };
        let mut m = serde_json::Map::new();
        m.insert("min".into(), v(&self.min));
        m.insert("max".into(), v(&self.max));
        m.insert("mean".into(), v(&self.mean));
        m.insert("std".into(), v(&self.std));
        m.insert("count".into(), json!([self.count]));
        for (k, (name, _)) in QUANTILES.iter().enumerate() {
            m.insert((*name).into(), v(&self.q[k]));
        }
        Value::Object(m)
    }

    /// The flat per-stat vectors, in the order `min, max, mean, std, q01…q99` (for Parquet).
    pub(crate) fn named(&self) -> Vec<(&'static str, &Vec<f64>)> {
        let mut v = vec![
            ("min", &self.min),
            ("max", &self.max),
            ("mean", &self.mean),
            ("std", &self.std),
        ];
        for (k, (name, _)) in QUANTILES.iter().enumerate() {
            v.push((name, &self.q[k]));
        }
        v
    }

    /// Rebuilds stats from the flat vectors of [`Self::named`] and a count.
    pub(crate) fn from_named(
        mut get: impl FnMut(&str) -> Option<Vec<f64>>,
        count: u64,
    ) -> Option<Self> {
        Some(FeatureStats {
            min: get("min")?,
            max: get("max")?,
            mean: get("mean")?,
            std: get("std")?,
            count,
            q: [
                get("q01")?,
                get("q10")?,
                get("q50")?,
                get("q90")?,
                get("q99")?,
            ],
        })
    }
}
