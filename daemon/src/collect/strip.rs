//! `last-episode.png`: a strip of evenly spaced frames of the episode just committed, so that a
//! person watching the dashboard sees what the robot did without opening the dataset.

use anyhow::Result;

/// Frames in the strip (fewer when the episode is shorter).
pub const FRAMES: usize = 8;

/// The strip of an episode's `frames` (`w`×`h` RGB each) as PNG bytes: up to [`FRAMES`]
/// of them side by side, first to last.
pub fn encode(frames: &[&[u8]], w: usize, h: usize) -> Result<Vec<u8>> {
    let n = frames.len().min(FRAMES);
    anyhow::ensure!(n > 0, "an episode without steps has no frames");
    let picks: Vec<usize> = (0..n)
        .map(|k| {
            if n == 1 {
                0
            } else {
                k * (frames.len() - 1) / (n - 1)
            }
        })
        .collect();
    let mut out = vec![0u8; h * w * n * 3];
    for (k, &i) in picks.iter().enumerate() {
        let img = frames[i];
        anyhow::ensure!(img.len() == h * w * 3, "frame {i} is not {w}x{h} RGB");
        for row in 0..h {
            let dst = (row * w * n + k * w) * 3;
            out[dst..dst + w * 3].copy_from_slice(&img[row * w * 3..(row + 1) * w * 3]);
        }
    }
    Ok(schema::image::encode_png(&out, (w * n) as u32, h as u32)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strip_puts_the_first_and_last_frames_at_its_ends() {
        let frames: Vec<Vec<u8>> = (0..20u8).map(|i| vec![i; 4 * 3 * 3]).collect();
        let refs: Vec<&[u8]> = frames.iter().map(Vec::as_slice).collect();
        let png = encode(&refs, 4, 3).unwrap();
        let (rgb, w, h) = schema::image::decode_png(&png).unwrap();
        assert_eq!((w, h), (4 * FRAMES as u32, 3));
        // Row 0: frame k's pixels hold its step index: 0 first, 19 last, increasing.
        let firsts: Vec<u8> = (0..FRAMES).map(|k| rgb[k * 4 * 3]).collect();
        assert_eq!(firsts[0], 0);
        assert_eq!(firsts[FRAMES - 1], 19);
        assert!(firsts.windows(2).all(|p| p[0] < p[1]), "{firsts:?}");
    }
}
