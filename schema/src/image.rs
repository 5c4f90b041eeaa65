//! PNG encoding and decoding of RGB8 step images (lossless, what LeRobot `image` columns hold),
//! and [`fit_to_camera`], the one centre-crop and resize that camera frames and uploaded example
//! photos both go through, so examples and observations match.

use crate::error::{Error, Result};

/// PSNR in dB of u8 pixels `got` against `want` (peak 255, over every channel); infinite when
/// they are equal. How far a video dataset's decoded frames are from the recorded ones.
pub fn psnr_db(got: &[u8], want: &[u8]) -> f64 {
    assert_eq!(got.len(), want.len(), "PSNR of images of different sizes");
    let se: f64 = got
        .iter()
        .zip(want)
        .map(|(a, b)| (f64::from(*a) - f64::from(*b)).powi(2))
        .sum();
    if se == 0.0 {
        return f64::INFINITY;
    }
    10.0 * (255.0f64 * 255.0 * got.len() as f64 / se).log10()
}

/// Encodes a `height × width × 3` RGB8 image as PNG.
pub fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(rgb.len() / 2 + 128);
    let err = |e: png::EncodingError| Error::InvalidSpec(format!("PNG encoding: {e}"));
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_filter(png::FilterType::Sub);
        let mut w = enc.write_header().map_err(err)?;
        w.write_image_data(rgb).map_err(err)?;
        w.finish().map_err(err)?;
    }
    Ok(out)
}

/// Decodes a PNG into RGB8 pixels, returning `(pixels, width, height)`.
pub fn decode_png(bytes: &[u8]) -> std::result::Result<(Vec<u8>, u32, u32), String> {
    let mut dec = png::Decoder::new(bytes);
    dec.set_transformations(png::Transformations::EXPAND);
    let mut r = dec.read_info().map_err(|e| format!("PNG: {e}"))?;
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).map_err(|e| format!("PNG: {e}"))?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        return Err(format!(
            "PNG is {:?} {:?}, expected 8-bit RGB",
            info.color_type, info.bit_depth
        ));
    }
    buf.truncate(info.buffer_size());
    Ok((buf, info.width, info.height))
}

/// Largest side of an uploaded image, in pixels (bigger ones are refused before decoding).
pub const MAX_SIDE: u32 = 8192;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psnr_matches_its_definition() {
        let a = vec![100u8; 12];
        // Off by one everywhere: mse 1, so 20·log10(255).
        let b: Vec<u8> = a.iter().map(|x| x + 1).collect();
        assert!((psnr_db(&a, &b) - 20.0 * 255f64.log10()).abs() < 1e-9);
        // One pixel off by 255 of 12: mse 255²/12.
        let mut c = a.clone();
        c[3] = 100 + 155;
        let want = 10.0 * (255f64.powi(2) / (155f64.powi(2) / 12.0)).log10();
        assert!((psnr_db(&c, &a) - want).abs() < 1e-9);
        assert_eq!(psnr_db(&a, &a), f64::INFINITY);
    }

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
