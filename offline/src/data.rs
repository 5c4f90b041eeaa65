//! Datasets as the offline models see them, read only through `schema`'s reader pinned to a
//! version: `--dataset NAME[@vN]`, random training windows of frames and actions, and the task
//! state of every frame (from `observation.environment_state`) for success labels.

use crate::error::{OfflineError, Result};
use schema::{DatasetReader, VersionSel, Window};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// A parsed `--dataset NAME[@vN]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DatasetArg {
    /// Dataset name.
    pub name: String,
    /// `None` = `CURRENT`.
    pub version: Option<String>,
    /// A bare version folder (e.g. made by `beed pull`) instead of a dataset in a data root.
    pub path: Option<std::path::PathBuf>,
}

impl std::str::FromStr for DatasetArg {
    type Err = OfflineError;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || OfflineError::DatasetArg(s.to_string());
        let as_path = Path::new(s);
        if as_path.join(schema::manifest::MANIFEST).is_file() {
            let name = as_path
                .canonicalize()
                .ok()
                .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                .unwrap_or_else(|| s.to_string());
            return Ok(DatasetArg {
                name,
                version: None,
                path: Some(as_path.to_path_buf()),
            });
        }
        let (name, version) = match s.split_once('@') {
            Some((n, v)) => (n, Some(v)),
            None => (s, None),
        };
        if name.is_empty() || name.contains('/') || name.contains("..") {
            return Err(bad());
        }
        if let Some(v) = version {
            // Same grammar as schema's VersionId: "v" then digits.
            let digits = v.strip_prefix('v').ok_or_else(bad)?;
            if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad());
            }
        }
        Ok(DatasetArg {
            name: name.to_string(),
            version: version.map(str::to_string),
            path: None,
        })
    }
}

impl DatasetArg {
    /// Opens the dataset version under data root `root`: a folder, or `s3://bucket/prefix`
    /// (the version is then pulled, checked, into `$BEED_CACHE/pulled/`, default
    /// `~/.cache/beed/pulled/`, and read from there).
    pub fn open(&self, root: &Path) -> Result<DatasetReader> {
        if let Some(p) = &self.path {
            return DatasetReader::open_version_dir(p).map_err(|err| OfflineError::Dataset {
                root: p.clone(),
                name: self.name.clone(),
                version: "the folder's".into(),
                err: Box::new(err),
            });
        }
        let sel = match &self.version {
            Some(v) => VersionSel::Pinned(v.clone()),
            None => VersionSel::Current,
        };
        let opened = match root.to_str().map(str::parse::<schema::store::Location>) {
            Some(Ok(loc @ schema::store::Location::S3 { .. })) => {
                let cache = schema::store::cache_dir().join("pulled");
                DatasetReader::open_location(&loc, &self.name, sel, &cache)
            }
            _ => DatasetReader::open(root, &self.name, sel),
        };
        opened.map_err(|err| OfflineError::Dataset {
            root: root.to_path_buf(),
            name: self.name.clone(),
            version: self.version.clone().unwrap_or_else(|| "CURRENT".into()),
            err: Box::new(err),
        })
    }
}

/// Every frame of episode `episode` (`len` steps) of `r`, the version of dataset `name`.
pub fn whole_episode(r: &DatasetReader, name: &str, episode: u64, len: usize) -> Result<Window> {
    r.window(episode, 0, len)
        .map_err(|err| OfflineError::Dataset {
            root: r.version_dir().to_path_buf(),
            name: name.to_string(),
            version: r.version().to_string(),
            err: Box::new(err),
        })
}

/// Which dataset version a model was trained on (recorded in every checkpoint).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DatasetRef {
    /// Dataset name.
    pub name: String,
    /// The version actually read (`v000003`), also when `CURRENT` was asked for.
    pub version: String,
    /// Episodes in that version.
    pub episodes: u64,
    /// Frames in that version.
    pub frames: u64,
    /// The env spec's domain (`drawer`, `blocks`, …), to refuse evaluating on another domain.
    #[serde(default)]
    pub domain: Option<String>,
}

impl DatasetRef {
    /// The reference of an opened reader.
    pub fn of(name: &str, r: &DatasetReader) -> Self {
        DatasetRef {
            name: name.to_string(),
            version: r.version().to_string(),
            episodes: r.episodes().len() as u64,
            frames: r.total_frames(),
            domain: Some(r.spec().domain.clone()),
        }
    }
}

/// One episode in memory: its frames (u8 HWC) and actions.
struct EpisodeFrames {
    images: Vec<u8>,
    actions: Vec<f32>,
    len: usize,
}

/// Every episode of a version long enough for `seq_len`-frame windows, held in memory as u8
/// (60 episodes × 50 frames × 64×64×3 ≈ 37 MB), so that batches cost no PNG decoding.
pub struct Sequences {
    episodes: Vec<EpisodeFrames>,
    /// Image side (square).
    pub image_size: usize,
    /// Action dimensions.
    pub action_dim: usize,
    /// Frames per window.
    pub seq_len: usize,
    /// Where the windows may start: (episode, first frame).
    starts: Vec<(usize, usize)>,
    /// Episodes per loaded dataset, in load order (one entry unless [`Sequences::append`]ed).
    parts: Vec<usize>,
}

/// Refuses to hold more than this many bytes of frames in memory; bigger datasets need a
/// streaming reader, which the CPU budget here never calls for.
const MAX_BYTES: usize = 4 << 30;

impl Sequences {
    /// Loads every episode of `r` (named `name` in errors) with at least `seq_len` frames.
    pub fn load(r: &DatasetReader, name: &str, seq_len: usize) -> Result<Self> {
        let spec = r.spec();
        let incompatible = |problem: String| OfflineError::Incompatible {
            name: format!("{name}@{}", r.version()),
            problem,
        };
        if spec.image.width != spec.image.height || spec.image.channels != 3 {
            return Err(incompatible(format!(
                "frames are {}x{}x{}; the models take square RGB frames",
                spec.image.width, spec.image.height, spec.image.channels
            )));
        }
        let bytes = r.total_frames() as usize * spec.image_len();
        if bytes > MAX_BYTES {
            return Err(incompatible(format!(
                "its frames take {} MB, more than the {} MB this loader holds in memory; train on \
                 an older, smaller version (NAME@vN)",
                bytes >> 20,
                MAX_BYTES >> 20
            )));
        }
        let mut episodes = Vec::new();
        let mut starts = Vec::new();
        for e in r.episodes() {
            let len = e.length as usize;
            if len < seq_len {
                continue;
            }
            let w = whole_episode(r, name, e.episode_index, len)?;
            let k = episodes.len();
            starts.extend((0..=len - seq_len).map(|s| (k, s)));
            episodes.push(EpisodeFrames {
                images: w.images,
                actions: w.action.iter().map(|a| a.clamp(-1.0, 1.0)).collect(),
                len,
            });
        }
        if starts.is_empty() {
            let longest = r.episodes().iter().map(|e| e.length).max().unwrap_or(0);
            return Err(incompatible(format!(
                "no episode has the {seq_len} frames one training window needs (longest: \
                 {longest}); collect longer episodes or use a preset with fewer frames"
            )));
        }
        Ok(Sequences {
            parts: vec![episodes.len()],
            episodes,
            image_size: spec.image.width as usize,
            action_dim: spec.action_dim(),
            seq_len,
            starts,
        })
    }

    /// Adds the episodes of another dataset (`name` in errors), which must have the same frame
    /// size, action size and window length.
    pub fn append(&mut self, other: Sequences, name: &str) -> Result<()> {
        let (a, b) = (
            (self.image_size, self.action_dim, self.seq_len),
            (other.image_size, other.action_dim, other.seq_len),
        );
        if a != b {
            return Err(OfflineError::Incompatible {
                name: name.to_string(),
                problem: format!(
                    "its frames, actions and windows are {b:?} (side, action size, frames), the \
                     datasets before it {a:?}: train on datasets of one camera and robot"
                ),
            });
        }
        let k0 = self.episodes.len();
        self.starts
            .extend(other.starts.into_iter().map(|(k, s)| (k + k0, s)));
        self.episodes.extend(other.episodes);
        self.parts.extend(other.parts);
        Ok(())
    }

    /// Number of distinct windows.
    pub fn windows(&self) -> usize {
        self.starts.len()
    }

    /// Number of episodes loaded.
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    /// Window indexes split by episode: `holdout` episodes' windows form the second list
    /// (validation), the others the first (training). The held-out episodes are the last ones
    /// of each loaded dataset, in proportion to its size, so that a union of a method's data and
    /// random data is validated on both.
    pub fn split(&self, holdout: usize) -> (Vec<usize>, Vec<usize>) {
        let total = self.episodes.len();
        let holdout = holdout.min(total);
        let mut share: Vec<usize> = self
            .parts
            .iter()
            .map(|&n| holdout * n / total.max(1))
            .collect();
        // What flooring left over goes to the first datasets that still have episodes.
        let mut left = holdout - share.iter().sum::<usize>();
        for (h, &n) in share.iter_mut().zip(&self.parts) {
            if left > 0 && *h < n {
                *h += 1;
                left -= 1;
            }
        }
        let mut held = vec![false; total];
        let mut start = 0;
        for (&n, &h) in self.parts.iter().zip(&share) {
            held[start + n - h..start + n]
                .iter_mut()
                .for_each(|x| *x = true);
            start += n;
        }
        (0..self.starts.len()).partition(|&i| !held[self.starts[i].0])
    }

    /// Episodes per loaded dataset, in load order.
    pub fn parts(&self) -> &[usize] {
        &self.parts
    }

    /// Window `i` of [`Self::windows`]: frames `[T,3,S,S]` in [0, 1] and actions `[T,A]`.
    pub fn window(&self, i: usize) -> (Tensor, Tensor) {
        let (k, s) = self.starts[i % self.starts.len()];
        let e = &self.episodes[k];
        debug_assert!(s + self.seq_len <= e.len);
        let il = self.image_size * self.image_size * 3;
        let img = &e.images[s * il..(s + self.seq_len) * il];
        let t = self.seq_len as i64;
        let sz = self.image_size as i64;
        let frames = Tensor::from_slice(img)
            .view([t, sz, sz, 3])
            .permute([0, 3, 1, 2])
            .to_kind(Kind::Float)
            / 255.0;
        let a = self.action_dim;
        let actions =
            Tensor::from_slice(&e.actions[s * a..(s + self.seq_len) * a]).view([t, a as i64]);
        (frames, actions)
    }

    /// A batch of windows by index: frames `[B,T,3,S,S]`, actions `[B,T,A]`.
    pub fn batch(&self, idx: &[usize], device: Device) -> (Tensor, Tensor) {
        let (f, a): (Vec<Tensor>, Vec<Tensor>) = idx.iter().map(|&i| self.window(i)).unzip();
        (
            Tensor::stack(&f, 0).to_device(device),
            Tensor::stack(&a, 0).to_device(device),
        )
    }
}

/// The task state a dataset frame records in `observation.environment_state`: names
/// `<object>.x|y|z` become object positions, every other name a joint (the sim's layout).
pub fn task_state(names: &[String], values: &[f32]) -> sim::TaskState {
    let mut ts = sim::TaskState::default();
    for (n, &v) in names.iter().zip(values) {
        match n.rsplit_once('.') {
            Some((obj, axis @ ("x" | "y" | "z"))) => {
                let i = match axis {
                    "x" => 0,
                    "y" => 1,
                    _ => 2,
                };
                if let Some(o) = ts.objects.iter_mut().find(|o| o.name == obj) {
                    o.pos[i] = v;
                } else {
                    let mut pos = [0.0; 3];
                    pos[i] = v;
                    ts.objects.push(sim::ObjectPos {
                        name: obj.to_string(),
                        pos,
                    });
                }
            }
            _ => ts.joints.push((n.clone(), v)),
        }
    }
    ts
}

/// Resizes `[N,3,H,W]` frames in [0, 1] to `size`×`size` (area averaging when shrinking).
pub fn resize(x: &Tensor, size: i64) -> Tensor {
    let s = x.size();
    if s[2] == size && s[3] == size {
        return x.shallow_clone();
    }
    if s[2] % size == 0 && s[2] > size {
        let k = s[2] / size;
        return x.avg_pool2d([k, k], [k, k], [0, 0], false, true, None::<i64>);
    }
    x.upsample_bilinear2d([size, size], false, None, None)
}
