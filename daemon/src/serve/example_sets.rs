//! Example sets stored by `beed serve` under `<data dir>/example-sets/<id>/`: the processed
//! images `NNN.png` (exactly the camera size, what a run loads through `examples_dir`),
//! `set.json` (what they are and where they came from) and `preview/contact-sheet.png`.
//!
//! Uploaded photos go through [`schema::image::fit_to_camera`], the centre crop to the camera's aspect ratio and
//! area-average resize that camera frames get, so examples and observations match.

use crate::collect::examples::{self, ExampleSet};
use schema::image::{decode_any_png, fit_to_camera};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `set.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SetInfo {
    /// Set id.
    pub id: String,
    /// Images in the set.
    pub count: usize,
    /// Width of the processed images (the camera's).
    pub width: u32,
    /// Height of the processed images.
    pub height: u32,
    /// `upload` or `generated`.
    pub source: String,
    /// The domain whose generator made them (generated sets).
    pub domain: Option<String>,
    /// Original file names and sizes (uploaded sets).
    pub originals: Vec<Original>,
    /// Creation time, seconds since the Unix epoch.
    pub created_unix: u64,
}

/// One uploaded file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Original {
    /// File name as uploaded.
    pub name: String,
    /// Its width.
    pub width: u32,
    /// Its height.
    pub height: u32,
}

/// Why an example set was refused.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// A file is not a decodable PNG, or is too big.
    #[error("{name}: {problem}")]
    BadImage {
        /// The file.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// The images do not all have the same size.
    #[error(
        "{name} is {w}×{h} but {first} is {fw}×{fh}: every example must have the same dimensions"
    )]
    Dimensions {
        /// The odd one.
        name: String,
        /// Its width.
        w: u32,
        /// Its height.
        h: u32,
        /// The first file.
        first: String,
        /// The first file's width.
        fw: u32,
        /// The first file's height.
        fh: u32,
    },
    /// The set is empty or too large.
    #[error("{0}")]
    Count(String),
    /// The sim could not generate the set.
    #[error("generating the example set: {0:#}")]
    Generate(anyhow::Error),
    /// Storing failed.
    #[error("storing the example set: {0:#}")]
    Store(anyhow::Error),
}

/// Processes uploaded PNGs `(name, bytes)` to the `w`×`h` camera and stores them as a new set.
pub fn create_uploaded(
    data_dir: &Path,
    files: &[(String, Vec<u8>)],
    w: u32,
    h: u32,
    max: usize,
) -> Result<SetInfo, SetError> {
    let (set, originals) = process_uploads(files, w, h, max)?;
    let info = SetInfo {
        id: new_id(),
        count: set.count,
        width: w,
        height: h,
        source: "upload".into(),
        domain: None,
        originals,
        created_unix: crate::runs::now_unix(),
    };
    store(data_dir, &set, &info)?;
    Ok(info)
}

/// Generates `count` example states of `domain` with the sim (the paper's generator) and stores
/// them as a new set. The env owns a GL context: call it on one thread from start to end.
pub fn create_generated(
    data_dir: &Path,
    domain: &str,
    count: usize,
    seed: u64,
    sim: &sim::SimConfig,
) -> Result<SetInfo, SetError> {
    let mut env = sim::make_env(domain, sim)
        .map_err(|e| SetError::Generate(anyhow::anyhow!("making the env: {e}")))?;
    let set = examples::generate(&mut env, count, seed, sim::examples::ExampleStyle::Paper)
        .map_err(SetError::Generate)?;
    let info = SetInfo {
        id: new_id(),
        count: set.count,
        width: sim.image.width,
        height: sim.image.height,
        source: "generated".into(),
        domain: Some(domain.to_string()),
        originals: Vec::new(),
        created_unix: crate::runs::now_unix(),
    };
    store(data_dir, &set, &info)?;
    Ok(info)
}

/// Decodes uploaded PNGs, checks that they share one size, and fits them to `width × height`.
pub fn process_uploads(
    files: &[(String, Vec<u8>)],
    width: u32,
    height: u32,
    max: usize,
) -> Result<(ExampleSet, Vec<Original>), SetError> {
    if files.is_empty() {
        return Err(SetError::Count(
            "no PNG files in the upload: send them as multipart fields named `file`".into(),
        ));
    }
    if files.len() > max {
        return Err(SetError::Count(format!(
            "{} images is more than max_examples_per_set = {max}",
            files.len()
        )));
    }
    let mut frames = Vec::with_capacity(files.len() * (width * height * 3) as usize);
    let mut originals: Vec<Original> = Vec::new();
    for (name, bytes) in files {
        let (rgb, w, h) = decode_any_png(bytes).map_err(|problem| SetError::BadImage {
            name: name.clone(),
            problem,
        })?;
        if let Some(f) = originals.first() {
            if (f.width, f.height) != (w, h) {
                return Err(SetError::Dimensions {
                    name: name.clone(),
                    w,
                    h,
                    first: f.name.clone(),
                    fw: f.width,
                    fh: f.height,
                });
            }
        }
        frames.extend(fit_to_camera(&rgb, w, h, width, height));
        originals.push(Original {
            name: name.clone(),
            width: w,
            height: h,
        });
    }
    let count = originals.len();
    Ok((ExampleSet { frames, count }, originals))
}

/// `<data dir>/example-sets/<id>`.
pub fn set_dir(data_dir: &Path, id: &str) -> PathBuf {
    data_dir.join("example-sets").join(id)
}

/// The contact sheet of the set in folder `dir`.
pub fn preview_path(dir: &Path) -> PathBuf {
    dir.join("preview").join("contact-sheet.png")
}

/// A new set id.
pub fn new_id() -> String {
    format!("es-{}", &uuid::Uuid::new_v4().simple().to_string()[..12])
}

/// Writes a set (images, `set.json`, the contact sheet) into a temporary folder and renames it into
/// place, so a set is either complete or absent.
pub fn store(data_dir: &Path, set: &ExampleSet, info: &SetInfo) -> Result<(), SetError> {
    let inner = || -> anyhow::Result<()> {
        let root = data_dir.join("example-sets");
        std::fs::create_dir_all(&root)?;
        let tmp = root.join(format!(".tmp-{}", info.id));
        let _ = std::fs::remove_dir_all(&tmp);
        let (w, h) = (info.width as usize, info.height as usize);
        examples::save(set, &tmp, w, h)?;
        let sheet = contact_sheet(&set.frames, w, h);
        // In a subfolder: a run loads every *.png of the set's folder as an example.
        std::fs::create_dir_all(tmp.join("preview"))?;
        std::fs::write(
            preview_path(&tmp),
            schema::image::encode_png(&sheet.0, sheet.1, sheet.2)?,
        )?;
        crate::runs::write_atomic(&tmp.join("set.json"), &serde_json::to_vec_pretty(info)?)?;
        std::fs::rename(&tmp, set_dir(data_dir, &info.id))?;
        std::fs::File::open(&root)?.sync_all()?;
        Ok(())
    };
    inner().map_err(SetError::Store)
}

/// Tiles the frames in a near-square grid with 2-pixel gaps: `(rgb, width, height)`.
pub fn contact_sheet(frames: &[u8], w: usize, h: usize) -> (Vec<u8>, u32, u32) {
    let n = frames.len() / (w * h * 3);
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    let rows = n.div_ceil(cols).max(1);
    let (sw, sh) = (cols * (w + 2), rows * (h + 2));
    let mut out = vec![255u8; sw * sh * 3];
    for (i, f) in frames.chunks_exact(w * h * 3).enumerate() {
        let (cx, cy) = ((i % cols) * (w + 2) + 1, (i / cols) * (h + 2) + 1);
        for y in 0..h {
            let dst = ((cy + y) * sw + cx) * 3;
            out[dst..dst + w * 3].copy_from_slice(&f[y * w * 3..(y + 1) * w * 3]);
        }
    }
    (out, sw as u32, sh as u32)
}

/// Reads a stored set's `set.json`.
pub fn load_info(data_dir: &Path, id: &str) -> Option<SetInfo> {
    let bytes = std::fs::read(set_dir(data_dir, id).join("set.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}
