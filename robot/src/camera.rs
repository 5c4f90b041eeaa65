//! Camera frames for a real robot: a [`Camera`] trait with two sources (frames served by the
//! bridge, or a V4L2 device here), the centre-crop/resize to the dataset's image size (the same
//! function the API applies to uploaded example photos), and frozen-camera detection.

use schema::image::fit_to_camera;
use std::sync::{Arc, Mutex};

/// One captured frame, any size.
#[derive(Clone, Debug, PartialEq)]
pub struct RawFrame {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major RGB8.
    pub rgb: Vec<u8>,
    /// Capture time on the source's monotonic clock, nanoseconds.
    pub stamp_ns: i64,
    /// Frame counter of the source.
    pub seq: u64,
}

impl RawFrame {
    /// Centre-crops and resizes to `w × h` RGB8.
    pub fn fit(&self, w: u32, h: u32) -> Vec<u8> {
        fit_to_camera(&self.rgb, self.width, self.height, w, h)
    }
}

/// Camera failures; each says what to check.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// No frame has arrived yet.
    #[error("no camera frame yet from {0}: is the camera connected and streaming?")]
    NoFrame(String),
    /// The device could not be opened or configured.
    #[error("camera {device}: {message}")]
    Device {
        /// Device path.
        device: String,
        /// What failed.
        message: String,
    },
    /// A frame's size does not match its byte count.
    #[error("camera frame of {width}×{height} has {len} bytes, expected {expected}")]
    BadFrame {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Bytes received.
        len: usize,
        /// Bytes expected.
        expected: usize,
    },
}

/// A source of the newest camera frame.
pub trait Camera: Send {
    /// The most recent frame (not a queued old one).
    fn latest(&mut self) -> Result<RawFrame, CameraError>;
    /// Where the frames come from, for messages.
    fn describe(&self) -> String;
}

/// The newest frame of a source, shared by whoever captures it and whoever reads it.
#[derive(Clone, Default)]
pub struct FrameSlot(Arc<Mutex<Option<RawFrame>>>);

impl FrameSlot {
    /// Replaces the frame.
    pub fn put(&self, f: RawFrame) {
        *self.0.lock().expect("camera slot") = Some(f);
    }

    /// A copy of the newest frame, or [`CameraError::NoFrame`] naming `source`.
    pub fn latest(&self, source: impl FnOnce() -> String) -> Result<RawFrame, CameraError> {
        self.0
            .lock()
            .expect("camera slot")
            .clone()
            .ok_or_else(|| CameraError::NoFrame(source()))
    }
}

/// Frames that ride on the bridge's replies: the env posts each reply's image into the slot.
#[derive(Clone, Default)]
pub struct BridgeCamera {
    slot: FrameSlot,
}

impl BridgeCamera {
    /// Stores a frame from a bridge reply, after checking its size.
    pub fn post(&self, f: RawFrame) -> Result<(), CameraError> {
        let expected = (f.width as usize)
            .checked_mul(f.height as usize)
            .and_then(|n| n.checked_mul(3))
            .unwrap_or(usize::MAX);
        if f.rgb.len() != expected || f.width == 0 || f.height == 0 {
            return Err(CameraError::BadFrame {
                width: f.width,
                height: f.height,
                len: f.rgb.len(),
                expected,
            });
        }
        self.slot.put(f);
        Ok(())
    }
}

impl Camera for BridgeCamera {
    fn latest(&mut self) -> Result<RawFrame, CameraError> {
        self.slot.latest(|| self.describe())
    }

    fn describe(&self) -> String {
        "the bridge".into()
    }
}

/// Detects a frozen camera: the timestamp stops advancing, or the pixels stop changing while
/// the arm moves (a pipeline re-stamping a stale buffer).
#[derive(Debug)]
pub struct FreezeDetector {
    limit: u32,
    last: Option<(i64, u64, Vec<u8>)>,
    stale_steps: u32,
}

/// End-effector travel (metres) over which an unchanged image is suspicious.
const MOVED_M: f64 = 0.005;

impl FreezeDetector {
    /// Flags a freeze after `limit` consecutive stale steps.
    pub fn new(limit: u32) -> Self {
        Self {
            limit,
            last: None,
            stale_steps: 0,
        }
    }

    /// Forgets history (a new episode, a reset).
    pub fn clear(&mut self) {
        self.last = None;
        self.stale_steps = 0;
    }

    /// Looks at the frame of one step and the end-effector travel since the last one; returns
    /// a description of the freeze once it has lasted `limit` steps.
    pub fn observe(&mut self, f: &RawFrame, moved_m: f64) -> Option<String> {
        let stale = match &self.last {
            None => false,
            Some((stamp, seq, rgb)) => {
                let same_time = f.stamp_ns <= *stamp && f.seq == *seq;
                let same_pixels = moved_m > MOVED_M && rgb == &f.rgb;
                same_time || same_pixels
            }
        };
        self.stale_steps = if stale { self.stale_steps + 1 } else { 0 };
        self.last = Some((f.stamp_ns, f.seq, f.rgb.clone()));
        (self.stale_steps >= self.limit).then(|| {
            format!(
                "the camera has given no fresh frame for {} steps (last frame #{} stamped \
                 {:.3} s): check the camera and its cable, then resume the run",
                self.stale_steps,
                f.seq,
                f.stamp_ns as f64 / 1e9
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64, stamp_ns: i64, px: u8) -> RawFrame {
        RawFrame {
            width: 4,
            height: 2,
            rgb: vec![px; 24],
            stamp_ns,
            seq,
        }
    }

    #[test]
    fn a_stuck_timestamp_or_stuck_pixels_under_motion_count_as_frozen() {
        let mut d = FreezeDetector::new(3);
        assert!(d.observe(&frame(1, 10, 0), 0.0).is_none());
        // A still scene with advancing stamps is fine, however long.
        for i in 2..20 {
            assert!(d.observe(&frame(i, i as i64 * 10, 0), 0.0).is_none());
        }
        // The same frame again and again: frozen on the third repeat.
        let f = frame(19, 190, 0);
        assert!(d.observe(&f, 0.0).is_none());
        assert!(d.observe(&f, 0.0).is_none());
        let msg = d.observe(&f, 0.0).expect("frozen");
        assert!(msg.contains("3 steps"), "{msg}");
        // A fresh frame clears it.
        assert!(d.observe(&frame(20, 200, 9), 0.0).is_none());
        // Advancing stamps but identical pixels while the arm moves: frozen too.
        for i in 21..23 {
            assert!(d.observe(&frame(i, i as i64 * 10, 9), 0.02).is_none());
        }
        assert!(d.observe(&frame(23, 230, 9), 0.02).is_some());
    }

    #[test]
    fn bridge_frames_are_checked_and_fitted() {
        let mut cam = BridgeCamera::default();
        assert!(matches!(cam.latest(), Err(CameraError::NoFrame(_))));
        let mut bad = frame(1, 1, 0);
        bad.rgb.pop();
        assert!(matches!(cam.post(bad), Err(CameraError::BadFrame { .. })));
        // 8×4: left half black, right half white; a 2×2 centre crop of 4×4 keeps both.
        let mut rgb = Vec::new();
        for _y in 0..4 {
            for x in 0..8 {
                rgb.extend([if x < 4 { 0 } else { 255 }; 3]);
            }
        }
        cam.post(RawFrame {
            width: 8,
            height: 4,
            rgb,
            stamp_ns: 5,
            seq: 1,
        })
        .unwrap();
        let out = cam.latest().unwrap().fit(2, 2);
        assert_eq!(out, vec![0, 0, 0, 255, 255, 255, 0, 0, 0, 255, 255, 255]);
    }
}
