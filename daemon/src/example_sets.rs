//! Example sets stored by `beed serve` under `<data dir>/example-sets/<id>/`: the processed
//! images `NNN.png` (exactly the camera size, what a run loads through `examples_dir`),
//! `set.json` (what they are and where they came from) and `preview/contact-sheet.png`.
//!
//! Uploaded photos go through [`fit_to_camera`], the centre crop to the camera's aspect ratio and
//! area-average resize that camera frames get, so examples and observations match.

use crate::collect::examples::{self, ExampleSet};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest side of an uploaded image, in pixels (bigger ones are refused before decoding).
pub const MAX_SIDE: u32 = 8192;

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
    /// Storing failed.
    #[error("storing the example set: {0:#}")]
    Store(anyhow::Error),
}

/// Decodes a PNG of any colour type into RGB8 `(pixels, width, height)`.
pub fn decode_any_png(bytes: &[u8]) -> Result<(Vec<u8>, u32, u32), String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut r = dec
        .read_info()
        .map_err(|e| format!("not a readable PNG ({e})"))?;
    let (w, h) = (r.info().width, r.info().height);
    if w > MAX_SIDE || h > MAX_SIDE {
        return Err(format!("{w}×{h} is larger than {MAX_SIDE}×{MAX_SIDE}"));
    }
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r
        .next_frame(&mut buf)
        .map_err(|e| format!("PNG data is truncated or corrupt ({e})"))?;
    let px = (w * h) as usize;
    let ch = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Indexed => return Err("indexed PNG was not expanded".into()),
    };
    let rgb = buf[..px * ch]
        .chunks_exact(ch)
        .flat_map(|p| {
            if ch >= 3 {
                [p[0], p[1], p[2]]
            } else {
                [p[0]; 3]
            }
        })
        .collect();
    Ok((rgb, w, h))
}

/// Centre-crops an RGB8 `w × h` image to the aspect ratio of `ow × oh` and resizes it there by
/// averaging the source pixels each output pixel covers (exact for downscaling, nearest-like
/// when upscaling). The camera path of a real robot must use this same function.
pub fn fit_to_camera(rgb: &[u8], w: u32, h: u32, ow: u32, oh: u32) -> Vec<u8> {
    if (w, h) == (ow, oh) {
        // Already the camera's size: the crop is empty and each output pixel is one input pixel.
        return rgb[..(w * h * 3) as usize].to_vec();
    }
    let (w, h, ow, oh) = (w as u64, h as u64, ow as u64, oh as u64);
    // Crop: the largest centred window with aspect ow:oh.
    let (cw, ch) = if w * oh > h * ow {
        (h * ow / oh, h)
    } else {
        (w, w * oh / ow)
    };
    let (cw, ch) = (cw.max(1), ch.max(1));
    let (x0, y0) = ((w - cw) / 2, (h - ch) / 2);
    let mut out = Vec::with_capacity((ow * oh * 3) as usize);
    for oy in 0..oh {
        let sy0 = y0 + oy * ch / oh;
        let sy1 = (y0 + ((oy + 1) * ch).div_ceil(oh)).max(sy0 + 1);
        for ox in 0..ow {
            let sx0 = x0 + ox * cw / ow;
            let sx1 = (x0 + ((ox + 1) * cw).div_ceil(ow)).max(sx0 + 1);
            let mut acc = [0u64; 3];
            for sy in sy0..sy1 {
                for sx in sx0..sx1 {
                    let i = ((sy * w + sx) * 3) as usize;
                    for c in 0..3 {
                        acc[c] += rgb[i + c] as u64;
                    }
                }
            }
            let n = (sy1 - sy0) * (sx1 - sx0);
            out.extend(acc.iter().map(|a| ((a + n / 2) / n) as u8));
        }
    }
    out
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
fn contact_sheet(frames: &[u8], w: usize, h: usize) -> (Vec<u8>, u32, u32) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_crops_the_centre_and_averages() {
        // 4×2 image: left half black, right half white; camera 2×2 → crop the centre 2×2.
        let mut rgb = Vec::new();
        for _y in 0..2 {
            for x in 0..4 {
                let v = if x < 2 { 0 } else { 255 };
                rgb.extend([v, v, v]);
            }
        }
        let out = fit_to_camera(&rgb, 4, 2, 2, 2);
        assert_eq!(out.len(), 12);
        assert_eq!(&out[0..3], &[0, 0, 0]);
        assert_eq!(&out[3..6], &[255, 255, 255]);
        // Downscale 4×4 → 2×2 averages 2×2 blocks.
        let img: Vec<u8> = (0..16u8).flat_map(|i| [i * 10; 3]).collect();
        let out = fit_to_camera(&img, 4, 4, 2, 2);
        // Pixels 0, 1, 4, 5 hold 0, 10, 40, 50: their rounded mean.
        assert_eq!(out[0], (10 + 40 + 50 + 2) / 4);
    }
}
