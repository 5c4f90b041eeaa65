//! The camera as video in a version (LeRobot v3.0's `dtype: "video"`): the codecs a dataset
//! may choose, encoding frames with the `ffmpeg` program into `videos/observation.image/…mp4`,
//! and decoding them back for beed's own reader.
//!
//! Why the program and not a crate: Debian's FFmpeg is the library LeRobot's decoders
//! (torchcodec, PyAV) are built against, so what beed writes is what they are known to read;
//! the Rust bindings would pin one FFmpeg ABI at build time. `BEED_FFMPEG` names another
//! binary.
//!
//! The codec settings were chosen from `docs/results/video/`: at 64×64, 4:2:0 chroma caps every
//! codec below 30 dB PSNR, so `h264` stores full-resolution chroma (yuv444p) at crf 10 (≥ 39 dB,
//! about 5× smaller than PNG). `av1` is LeRobot's own default (SVT-AV1, yuv420p, crf 30), for
//! camera-sized frames. Both put a keyframe every 2 frames, as LeRobot does, so a random
//! access decodes at most one frame it does not return.

use crate::error::{Error, Result};
use crate::spec::EnvSpec;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// How a dataset's versions store the camera as video.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VideoCodec {
    /// H.264 (libx264), yuv444p, crf 10: near-lossless colour at any size.
    H264,
    /// AV1 (SVT-AV1), yuv420p, crf 30: LeRobot's default, for large camera frames.
    Av1,
}

/// Frames between keyframes (LeRobot's `g`).
pub const GOP: u32 = 2;

impl VideoCodec {
    /// Parses a config value: `"off"` (PNG frames in Parquet), `"h264"` or `"av1"`.
    pub fn parse_option(s: &str) -> std::result::Result<Option<VideoCodec>, String> {
        match s {
            "off" => Ok(None),
            "h264" => Ok(Some(VideoCodec::H264)),
            "av1" => Ok(Some(VideoCodec::Av1)),
            other => Err(format!(
                "video = {other:?} is not one of \"off\", \"h264\", \"av1\""
            )),
        }
    }

    /// The name in `info.json`'s `video.codec` and in configs.
    pub fn name(self) -> &'static str {
        match self {
            VideoCodec::H264 => "h264",
            VideoCodec::Av1 => "av1",
        }
    }

    /// The ffmpeg encoder.
    fn encoder(self) -> &'static str {
        match self {
            VideoCodec::H264 => "libx264",
            VideoCodec::Av1 => "libsvtav1",
        }
    }

    /// Pixel format of the stream.
    pub fn pix_fmt(self) -> &'static str {
        match self {
            VideoCodec::H264 => "yuv444p",
            VideoCodec::Av1 => "yuv420p",
        }
    }

    /// Constant rate factor.
    pub fn crf(self) -> u32 {
        match self {
            VideoCodec::H264 => 10,
            VideoCodec::Av1 => 30,
        }
    }

    /// What `meta/beed.json` records of the encoding.
    pub(crate) fn describe(self) -> Value {
        json!({"codec": self.name(), "encoder": self.encoder(), "pix_fmt": self.pix_fmt(),
               "crf": self.crf(), "g": GOP})
    }

    /// The feature's `info` in `meta/info.json`, as LeRobot's writer fills it.
    pub(crate) fn info(self, spec: &EnvSpec) -> Value {
        json!({
            "video.height": spec.image.height,
            "video.width": spec.image.width,
            "video.codec": self.name(),
            "video.pix_fmt": self.pix_fmt(),
            "video.is_depth_map": false,
            "video.fps": spec.fps,
            "video.channels": spec.image.channels,
            "has_audio": false,
        })
    }
}

/// The ffmpeg program: `BEED_FFMPEG`, else `ffmpeg` on `PATH`.
fn ffmpeg() -> PathBuf {
    std::env::var_os("BEED_FFMPEG")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("ffmpeg"))
}

fn tool_error(problem: impl std::fmt::Display) -> Error {
    Error::Tool(format!(
        "{problem}. Video datasets need the ffmpeg program with libx264 and libsvtav1 \
         (Debian: apt-get install ffmpeg, or `bash scripts/setup.sh --test`; another binary: \
         BEED_FFMPEG=/path/to/ffmpeg), or set video = \"off\" to store PNG frames"
    ))
}

/// Fails with a clear error unless ffmpeg runs and has `codec`'s encoder (checked when a writer
/// opens a video dataset, so a run fails at its start rather than at its first cut).
pub fn check_encoder(codec: VideoCodec) -> Result<()> {
    let out = Command::new(ffmpeg())
        .args(["-hide_banner", "-encoders"])
        .output()
        .map_err(|e| tool_error(format!("cannot run {}: {e}", ffmpeg().display())))?;
    let listed = String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|l| l.split_whitespace().nth(1) == Some(codec.encoder()));
    if !out.status.success() || !listed {
        return Err(tool_error(format!(
            "{} has no {} encoder (needed for video = {:?})",
            ffmpeg().display(),
            codec.encoder(),
            codec.name()
        )));
    }
    Ok(())
}

/// Reads a child's stderr on a thread, so that a chatty ffmpeg never blocks on a full pipe.
fn drain(mut r: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = r.read_to_string(&mut s);
        s
    })
}

/// One mp4 file being written: frames are piped to ffmpeg as they come, so a cut holds one
/// episode's frames in memory, not a file's.
pub(crate) struct Encoder {
    child: Child,
    stdin: Option<ChildStdin>,
    stderr: Option<std::thread::JoinHandle<String>>,
    path: PathBuf,
    frame_len: usize,
    /// Frames written so far.
    pub frames: u64,
}

impl Encoder {
    /// Starts encoding `spec`-sized rgb24 frames at `spec.fps` into a new file at `path`.
    pub fn start(path: &Path, spec: &EnvSpec, codec: VideoCodec) -> Result<Self> {
        let size = format!("{}x{}", spec.image.width, spec.image.height);
        let fps = spec.fps.to_string();
        let mut cmd = Command::new(ffmpeg());
        cmd.args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", &size])
            .args(["-framerate", &fps, "-i", "pipe:0", "-an"])
            .args(["-c:v", codec.encoder(), "-pix_fmt", codec.pix_fmt()])
            .args(["-g", &GOP.to_string(), "-crf", &codec.crf().to_string()]);
        if codec == VideoCodec::Av1 {
            // SVT-AV1 prints a banner on stderr at every start; keep the log for errors.
            cmd.args(["-svtav1-params", "log-level=1"]);
        }
        // Frame i is at i / fps exactly: constant frame rate, no dropped or duplicated frames.
        cmd.args(["-fps_mode", "passthrough", "-f", "mp4"])
            .arg(path);
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| tool_error(format!("cannot run {}: {e}", ffmpeg().display())))?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(drain);
        Ok(Encoder {
            child,
            stdin,
            stderr,
            path: path.to_path_buf(),
            frame_len: spec.image_len(),
            frames: 0,
        })
    }

    /// Appends one rgb24 frame.
    pub fn push(&mut self, frame: &[u8]) -> Result<()> {
        debug_assert_eq!(frame.len(), self.frame_len);
        let stdin = self.stdin.as_mut().expect("open until finish");
        if let Err(e) = stdin.write_all(frame) {
            // ffmpeg exited early: its own message says why.
            self.stdin = None;
            let _ = self.child.wait();
            let log = self.stderr.take().and_then(|h| h.join().ok());
            return Err(tool_error(format!(
                "{}: ffmpeg stopped taking frames ({e}): {}",
                self.path.display(),
                log.unwrap_or_default().trim()
            )));
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes the stream, waits for ffmpeg, and fsyncs the file.
    pub fn finish(mut self) -> Result<()> {
        drop(self.stdin.take());
        let status = self
            .child
            .wait()
            .map_err(|e| crate::error::Error::io(&self.path, "waiting for ffmpeg", e))?;
        let log = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        if !status.success() {
            return Err(tool_error(format!(
                "{}: ffmpeg failed ({status}): {}",
                self.path.display(),
                log.trim()
            )));
        }
        use crate::error::IoContext;
        std::fs::File::open(&self.path)
            .and_then(|f| f.sync_all())
            .at(&self.path, "fsync")
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        // A build that fails midway must not leave ffmpeg running.
        if self.stdin.is_some() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Decodes `n` rgb24 frames starting at frame `first` of the mp4 at `path` (frame `i` is at
/// `i / fps`), for beed's own reader.
pub(crate) fn decode(path: &Path, spec: &EnvSpec, first: u64, n: usize) -> Result<Vec<u8>> {
    // Half a frame early: the seek lands on frame `first` whatever the float rounding.
    let start = ((first as f64 - 0.5) / spec.fps as f64).max(0.0);
    let out = Command::new(ffmpeg())
        .args(["-hide_banner", "-loglevel", "error", "-nostdin"])
        .args(["-ss", &format!("{start:.6}"), "-i"])
        .arg(path)
        .args(["-frames:v", &n.to_string(), "-fps_mode", "passthrough"])
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| tool_error(format!("cannot run {}: {e}", ffmpeg().display())))?;
    let want = n * spec.image_len();
    if !out.status.success() || out.stdout.len() != want {
        return Err(Error::corrupt(
            path,
            format!(
                "decoding frames {first}..{} gave {} of {want} bytes: {}",
                first + n as u64,
                out.stdout.len(),
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        ));
    }
    Ok(out.stdout)
}

/// Fails unless every step of an episode is at `frame_index / fps` (within LeRobot's default
/// tolerance), as a constant-rate video stores it.
pub(crate) fn check_timestamps(uuid: &uuid::Uuid, stamps: &[f32], fps: u32) -> Result<()> {
    for (i, t) in stamps.iter().enumerate() {
        let want = i as f64 / fps as f64;
        if (f64::from(*t) - want).abs() > 1e-4 {
            return Err(Error::InvalidEpisode {
                uuid: uuid.to_string(),
                problem: format!(
                    "step {i} is at {t} s, not {want} s: a video dataset stores frames at \
                     frame_index / fps; record at a constant rate or use video = \"off\""
                ),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_parse_and_unknown_ones_are_named() {
        assert_eq!(VideoCodec::parse_option("off"), Ok(None));
        assert_eq!(VideoCodec::parse_option("h264"), Ok(Some(VideoCodec::H264)));
        assert_eq!(VideoCodec::parse_option("av1"), Ok(Some(VideoCodec::Av1)));
        let e = VideoCodec::parse_option("hevc").unwrap_err();
        assert!(e.contains("\"hevc\"") && e.contains("\"av1\""), "{e}");
    }

    #[test]
    fn off_rate_timestamps_are_refused() {
        let u = uuid::Uuid::nil();
        assert!(check_timestamps(&u, &[0.0, 0.05, 0.1], 20).is_ok());
        let e = check_timestamps(&u, &[0.0, 0.05, 0.11], 20).unwrap_err();
        assert!(e.to_string().contains("step 2"), "{e}");
    }
}
