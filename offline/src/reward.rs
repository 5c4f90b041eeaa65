//! Training the reward classifier from a labelled set of 64×64 frames: either two PNG folders
//! (positives, negatives: the real-robot route, 100 / 200 images in the paper) or dataset
//! frames labelled by a sim task's success predicate, evaluated between the episode's first
//! frame and each frame on the recorded `observation.environment_state` (no re-simulation:
//! the state in the dataset is the simulator's own ground truth at that frame).

use crate::ckpt::{self, Meta, TrainingInfo};
use crate::data::{self, DatasetRef};
use crate::error::{io, OfflineError, Result};
use crate::models::reward::{RewardNet, REWARD_IMAGE};
use crate::train::progress_bar;
use bee::optim::Adam;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use schema::DatasetReader;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

/// Frames with labels: `images` `[N,3,64,64]` u8, `labels` (true = task solved).
pub struct LabelledSet {
    /// The frames, u8 NCHW.
    pub images: Tensor,
    /// One label per frame.
    pub labels: Vec<bool>,
    /// What the labels mean, for the checkpoint.
    pub description: String,
}

impl LabelledSet {
    /// Positives and negatives count.
    pub fn counts(&self) -> (usize, usize) {
        let p = self.labels.iter().filter(|l| **l).count();
        (p, self.labels.len() - p)
    }
}

fn read_folder(dir: &Path) -> Result<Vec<Vec<u8>>> {
    let bad = |problem: String| OfflineError::Images {
        path: dir.to_path_buf(),
        problem,
    };
    let rd = std::fs::read_dir(dir).map_err(|e| bad(format!("cannot list it ({e})")))?;
    let mut files: Vec<_> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(bad("holds no .png files".into()));
    }
    files
        .iter()
        .map(|p| {
            let bytes = io(p, std::fs::read(p))?;
            let (px, w, h) =
                schema::image::decode_png(&bytes).map_err(|e| OfflineError::Images {
                    path: p.clone(),
                    problem: format!("not a readable PNG: {e}"),
                })?;
            if (w, h) != (REWARD_IMAGE as u32, REWARD_IMAGE as u32)
                || px.len() != (w * h * 3) as usize
            {
                return Err(OfflineError::Images {
                    path: p.clone(),
                    problem: format!(
                        "is {w}x{h} ({} bytes); the classifier takes 64x64 RGB",
                        px.len()
                    ),
                });
            }
            Ok(px)
        })
        .collect()
}

fn to_nchw(frames: &[u8], n: usize) -> Tensor {
    let s = REWARD_IMAGE;
    Tensor::from_slice(frames)
        .view([n as i64, s, s, 3])
        .permute([0, 3, 1, 2])
        .contiguous()
}

/// The set from a folder of positive and a folder of negative 64×64 RGB PNGs.
pub fn from_folders(positives: &Path, negatives: &Path) -> Result<LabelledSet> {
    let pos = read_folder(positives)?;
    let neg = read_folder(negatives)?;
    let labels: Vec<bool> = pos
        .iter()
        .map(|_| true)
        .chain(neg.iter().map(|_| false))
        .collect();
    let flat: Vec<u8> = pos.into_iter().chain(neg).flatten().collect();
    Ok(LabelledSet {
        images: to_nchw(&flat, labels.len()),
        labels,
        description: format!(
            "PNG folders {} (1) / {} (0)",
            positives.display(),
            negatives.display()
        ),
    })
}

/// The set from every frame of `r` (at most `max_frames`, evenly spaced), labelled by `task`'s
/// success predicate from the episode's first frame to that frame.
pub fn from_dataset(
    r: &DatasetReader,
    name: &str,
    task: &sim::DownstreamTask,
    max_frames: usize,
) -> Result<LabelledSet> {
    let spec = r.spec();
    let incompatible = |problem: String| OfflineError::Incompatible {
        name: format!("{name}@{}", r.version()),
        problem,
    };
    if spec.env_state_names.is_empty() {
        return Err(incompatible(
            "it records no environment state (a real-robot dataset?), so frames cannot be labelled by a \
             success predicate; label images by hand and use --positives/--negatives"
                .into(),
        ));
    }
    if spec.domain != task.domain {
        return Err(incompatible(format!(
            "it is {} data; task {} runs in the {} domain",
            spec.domain, task.name, task.domain
        )));
    }
    if (spec.image.width, spec.image.height) != (REWARD_IMAGE as u32, REWARD_IMAGE as u32) {
        return Err(incompatible(format!(
            "frames are {}x{}; the classifier takes 64x64",
            spec.image.width, spec.image.height
        )));
    }
    let total = r.total_frames() as usize;
    let stride = total.div_ceil(max_frames.max(1)).max(1);
    let (mut flat, mut labels) = (Vec::new(), Vec::new());
    let mut global = 0usize;
    let es = spec.env_state_names.len();
    let il = spec.image_len();
    for e in r.episodes() {
        let w = data::whole_episode(r, name, e.episode_index, e.length as usize)?;
        let start = data::task_state(&spec.env_state_names, &w.env_state[..es]);
        for t in 0..w.len {
            if global.is_multiple_of(stride) {
                let st =
                    data::task_state(&spec.env_state_names, &w.env_state[t * es..(t + 1) * es]);
                labels.push(task.success.check(&start, &st));
                flat.extend_from_slice(&w.images[t * il..(t + 1) * il]);
            }
            global += 1;
        }
    }
    let set = LabelledSet {
        images: to_nchw(&flat, labels.len()),
        labels,
        description: format!(
            "success of {} on {name}@{} (environment state, from each episode's start)",
            task.name,
            r.version()
        ),
    };
    let (p, n) = set.counts();
    if p == 0 || n == 0 {
        return Err(incompatible(format!(
            "its frames give {p} positives and {n} negatives for {}; a classifier needs both (collect \
             more, e.g. with BEE, or use PNG folders)",
            task.name
        )));
    }
    Ok(set)
}

/// Classifier training settings (saved in its checkpoint).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardConfig {
    /// Iterations.
    pub iterations: usize,
    /// Frames per batch (half positives, half negatives).
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Crop augmentation padding (the paper's 4 px).
    pub crop_pad: i64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            iterations: 600,
            batch: 32,
            lr: 1e-3,
            crop_pad: 4,
        }
    }
}

/// A trained classifier and its figures.
pub struct TrainedReward {
    /// The network.
    pub net: RewardNet,
    /// Its variables.
    pub vs: VarStore,
    /// Balanced accuracy on the held-out tenth of each class.
    pub heldout_accuracy: f64,
    /// Loss per iteration.
    pub losses: Vec<f64>,
    /// Training figures.
    pub info: TrainingInfo,
}

fn float(images: &Tensor, idx: &[i64], device: Device) -> Tensor {
    images
        .index_select(0, &Tensor::from_slice(idx))
        .to_device(device)
        .to_kind(Kind::Float)
        / 255.0
}

/// Trains on balanced batches with crop augmentation; holds out a tenth of each class. The
/// convolutions compute in `precision` (resolved: `Fp32` or `Bf16`).
pub fn train_reward(
    set: &LabelledSet,
    cfg: &RewardConfig,
    seed: u64,
    device: Device,
    progress: bool,
    threads: usize,
    precision: bee::Precision,
) -> Result<TrainedReward> {
    tch::manual_seed(seed as i64);
    let mut rng = StdRng::seed_from_u64(seed);
    let split = |want: bool| -> (Vec<i64>, Vec<i64>) {
        let all: Vec<i64> = (0..set.labels.len())
            .filter(|&i| set.labels[i] == want)
            .map(|i| i as i64)
            .collect();
        let held = all.len() / 10;
        // Every 10th frame is held out: frames of an episode are similar, so this measures
        // interpolation, not generalisation; the CLI says so.
        let (mut t, mut h) = (Vec::new(), Vec::new());
        for (k, &i) in all.iter().enumerate() {
            if held > 0 && k % 10 == 9 {
                h.push(i);
            } else {
                t.push(i);
            }
        }
        (t, h)
    };
    let (pos_t, pos_h) = split(true);
    let (neg_t, neg_h) = split(false);
    if pos_t.is_empty() || neg_t.is_empty() {
        return Err(OfflineError::Config(
            "the labelled set needs at least one positive and one negative".into(),
        ));
    }
    let vs = VarStore::new(device);
    let net = RewardNet::with_kind(&vs.root(), precision.kind());
    let mut adam = Adam::new(&vs, cfg.lr);
    let bar = progress_bar(progress, cfg.iterations as u64);
    let t0 = Instant::now();
    let mut losses = Vec::with_capacity(cfg.iterations);
    let half = (cfg.batch / 2).max(1);
    for _ in 0..cfg.iterations {
        let mut idx: Vec<i64> = (0..half)
            .map(|_| pos_t[rng.gen_range(0..pos_t.len())])
            .collect();
        idx.extend((0..half).map(|_| neg_t[rng.gen_range(0..neg_t.len())]));
        let x = bee::augment::random_crop(&float(&set.images, &idx, device), cfg.crop_pad);
        let y = Tensor::cat(
            &[
                Tensor::ones([half as i64], (Kind::Float, device)),
                Tensor::zeros([half as i64], (Kind::Float, device)),
            ],
            0,
        );
        let loss = net.forward(&x).binary_cross_entropy_with_logits::<Tensor>(
            &y,
            None,
            None,
            tch::Reduction::Mean,
        );
        adam.backward_step(&loss);
        losses.push(loss.double_value(&[]));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let acc = |idx: &[i64], want: bool| -> f64 {
        if idx.is_empty() {
            return f64::NAN;
        }
        tch::no_grad(|| {
            let logits = net.forward(&float(&set.images, idx, device));
            let hit = if want { logits.gt(0.0) } else { logits.le(0.0) };
            hit.to_kind(Kind::Float).mean(Kind::Float).double_value(&[])
        })
    };
    let heldout_accuracy = (acc(&pos_h, true) + acc(&neg_h, false)) / 2.0;
    let tail = &losses[losses.len().saturating_sub(50)..];
    let info = TrainingInfo {
        iterations: cfg.iterations,
        seconds: t0.elapsed().as_secs_f64(),
        final_loss: tail.iter().sum::<f64>() / tail.len().max(1) as f64,
        threads,
        seed,
        precision: precision.as_str().into(),
    };
    Ok(TrainedReward {
        net,
        vs,
        heldout_accuracy,
        losses,
        info,
    })
}

/// Saves the classifier into `out`: weights, `model.json` (with the dataset version when the
/// labels came from one), `loss.csv`, `loss.png`.
pub fn save_reward(
    out: &Path,
    t: &TrainedReward,
    cfg: &RewardConfig,
    set: &LabelledSet,
    dataset: Option<DatasetRef>,
) -> Result<()> {
    let meta = Meta {
        kind: "reward".into(),
        format: ckpt::FORMAT,
        config: cfg.clone(),
        dataset,
        more_datasets: Vec::new(),
        labels: Some(format!(
            "{}; {} positives, {} negatives; held-out balanced accuracy {:.3}",
            set.description,
            set.counts().0,
            set.counts().1,
            t.heldout_accuracy
        )),
        training: t.info.clone(),
        written_by: format!("bee-offline {}", env!("CARGO_PKG_VERSION")),
    };
    ckpt::save(out, &meta, &t.vs)?;
    let p = out.join("loss.csv");
    let csv: String = std::iter::once("iteration,bce\n".to_string())
        .chain(
            t.losses
                .iter()
                .enumerate()
                .map(|(i, l)| format!("{i},{l}\n")),
        )
        .collect();
    io(&p, std::fs::write(&p, csv))?;
    plot::line_chart(
        &out.join("loss.png"),
        &plot::Chart {
            title: "reward classifier training",
            x_label: "iteration",
            y_label: "BCE (log)",
            y_range: None,
            log_y: true,
            integer_x: true,
            ..Default::default()
        },
        &[plot::Series {
            label: "BCE (mean of 20)".into(),
            points: plot::rolling_mean(&t.losses, 20),
        }],
    )?;
    Ok(())
}

/// Loads a reward checkpoint folder, its convolutions computing in `kind`.
pub fn load_reward(
    dir: &Path,
    device: Device,
    kind: Kind,
) -> Result<(RewardNet, VarStore, Meta<RewardConfig>)> {
    let meta: Meta<RewardConfig> = ckpt::load_meta(dir, "reward")?;
    let mut vs = VarStore::new(device);
    let net = RewardNet::with_kind(&vs.root(), kind);
    ckpt::load_weights(dir, &mut vs)?;
    vs.freeze();
    Ok((net, vs, meta))
}
