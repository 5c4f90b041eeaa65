//! A V4L2 camera on this machine (feature `v4l`): a capture thread keeps only the newest frame,
//! so a step never reads a queued old one. YUYV and RGB3 formats are decoded here; cameras that
//! offer only MJPEG need a bridge-side camera instead.

use super::camera::{Camera, CameraError, FrameSlot, RawFrame};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, FourCC};

/// A V4L2 capture device.
pub struct V4lCamera {
    device: String,
    latest: FrameSlot,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl V4lCamera {
    /// Opens `device`, asks for `width × height` YUYV (or RGB3), and starts capturing.
    pub fn open(device: &str, width: u32, height: u32) -> Result<Self, CameraError> {
        let latest = FrameSlot::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let (dev_path, slot, flag) = (device.to_string(), latest.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("v4l-capture".into())
            .spawn(move || capture_loop(&dev_path, width, height, &slot, &flag, ready_tx))
            .map_err(|e| CameraError::Device {
                device: device.into(),
                message: format!("spawning the capture thread: {e}"),
            })?;
        let err = |message: String| CameraError::Device {
            device: device.into(),
            message,
        };
        match ready_rx.recv_timeout(Duration::from_secs(5)) {
            Ok(Ok(())) => {}
            Ok(Err(m)) => return Err(err(m)),
            Err(_) => return Err(err("the device did not start streaming within 5 s".into())),
        }
        Ok(Self {
            device: device.into(),
            latest,
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for V4lCamera {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Camera for V4lCamera {
    fn latest(&mut self) -> Result<RawFrame, CameraError> {
        self.latest.latest(|| self.describe())
    }

    fn describe(&self) -> String {
        format!("V4L2 device {}", self.device)
    }
}

fn capture_loop(
    path: &str,
    width: u32,
    height: u32,
    slot: &FrameSlot,
    stop: &AtomicBool,
    ready: mpsc::Sender<Result<(), String>>,
) {
    let opened = (|| -> Result<(Device, v4l::Format), String> {
        let dev = Device::with_path(path).map_err(|e| {
            format!("cannot open it ({e}): check the path and that this user is in group 'video'")
        })?;
        let mut fmt = dev
            .format()
            .map_err(|e| format!("reading its format: {e}"))?;
        fmt.width = width;
        fmt.height = height;
        fmt.fourcc = FourCC::new(b"YUYV");
        let fmt = dev
            .set_format(&fmt)
            .map_err(|e| format!("setting the format: {e}"))?;
        if fmt.fourcc != FourCC::new(b"YUYV") && fmt.fourcc != FourCC::new(b"RGB3") {
            return Err(format!(
                "it offers {} but only YUYV or RGB3 are decoded here; serve the camera from \
                 the bridge instead (camera.source = \"bridge\")",
                fmt.fourcc
            ));
        }
        Ok((dev, fmt))
    })();
    let (dev, fmt) = match opened {
        Ok(x) => x,
        Err(m) => {
            let _ = ready.send(Err(m));
            return;
        }
    };
    let mut stream = match Stream::with_buffers(&dev, Type::VideoCapture, 4) {
        Ok(s) => s,
        Err(e) => {
            let _ = ready.send(Err(format!("starting the stream: {e}")));
            return;
        }
    };
    stream.set_timeout(Duration::from_millis(500));
    let _ = ready.send(Ok(()));
    let t0 = Instant::now();
    let mut seq = 0u64;
    while !stop.load(Ordering::SeqCst) {
        let Ok((buf, _meta)) = stream.next() else {
            // A timeout or a vanished device: keep the old frame (the freeze detector notices
            // if it lasts) without spinning on an error that returns at once.
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        let (w, h) = (fmt.width as usize, fmt.height as usize);
        let yuyv = fmt.fourcc == FourCC::new(b"YUYV");
        let (bpp, stride) = (if yuyv { 2 } else { 3 }, fmt.stride as usize);
        let stride = if stride >= w * bpp { stride } else { w * bpp };
        if w == 0 || h == 0 || buf.len() < stride * (h - 1) + w * bpp {
            // A short (torn) buffer: skip it; the next frame replaces it.
            continue;
        }
        // Rows may be padded to `stride` bytes.
        let packed: Vec<u8> = (0..h)
            .flat_map(|y| &buf[y * stride..y * stride + w * bpp])
            .copied()
            .collect();
        let rgb = if yuyv {
            yuyv_to_rgb(&packed, fmt.width, fmt.height)
        } else {
            packed
        };
        seq += 1;
        slot.put(RawFrame {
            width: fmt.width,
            height: fmt.height,
            rgb,
            // Stamped here on our monotonic clock: driver timestamps differ between drivers.
            stamp_ns: t0.elapsed().as_nanos() as i64,
            seq,
        });
    }
}

/// Converts packed YUYV 4:2:2 (BT.601, limited range) to RGB8.
pub fn yuyv_to_rgb(buf: &[u8], w: u32, h: u32) -> Vec<u8> {
    let n = (w * h) as usize;
    let mut out = Vec::with_capacity(n * 3);
    for px in buf.chunks_exact(4).take(n / 2) {
        let (y0, u, y1, v) = (px[0] as f32, px[1] as f32, px[2] as f32, px[3] as f32);
        for y in [y0, y1] {
            let c = 1.164 * (y - 16.0);
            let (d, e) = (u - 128.0, v - 128.0);
            out.push((c + 1.596 * e).round().clamp(0.0, 255.0) as u8);
            out.push((c - 0.392 * d - 0.813 * e).round().clamp(0.0, 255.0) as u8);
            out.push((c + 2.017 * d).round().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_greys_and_a_missing_device_is_a_clear_error() {
        // Limited-range black (16), mid grey (126), white (235), with neutral chroma.
        let rgb = yuyv_to_rgb(&[16, 128, 235, 128, 126, 128, 126, 128], 4, 1);
        assert_eq!(&rgb[..3], &[0, 0, 0]);
        assert_eq!(&rgb[3..6], &[255, 255, 255]);
        assert_eq!(&rgb[6..9], &[128, 128, 128]);
        let Err(e) = V4lCamera::open("/dev/video-does-not-exist", 640, 480) else {
            panic!("opened a missing device");
        };
        let msg = e.to_string();
        assert!(
            msg.contains("/dev/video-does-not-exist") && msg.contains("cannot open"),
            "{msg}"
        );
    }
}
