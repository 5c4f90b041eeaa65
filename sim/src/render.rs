//! Headless RGB rendering of a MuJoCo model through EGL (Mesa's llvmpipe on CPU machines).
//!
//! A GL context belongs to the thread that made it: build the renderer on the thread that steps
//! the env, and keep both there.

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::{MjRenderer, RendererError};
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use mujoco_rs::wrappers::mj_model::MjtObjBase;
use std::path::Path;

pub use env_api::RenderError;

/// An RGB frame, row-major, `height × width × 3` bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height * width * 3` bytes, top row first.
    pub rgb: Vec<u8>,
}

impl Frame {
    /// Number of distinct RGB colours in the frame (a blank frame has one).
    pub fn distinct_colours(&self) -> usize {
        let mut seen: Vec<[u8; 3]> = self
            .rgb
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        seen.sort_unstable();
        seen.dedup();
        seen.len()
    }

    /// Encodes the frame as PNG bytes.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            // Writing into a Vec cannot fail for a well-formed frame.
            let mut w = enc.write_header().expect("png header");
            w.write_image_data(&self.rgb).expect("png data");
        }
        out
    }

    /// Writes the frame as a PNG file.
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        std::fs::write(path, self.to_png()).map_err(|source| RenderError::Write {
            path: path.display().to_string(),
            source,
        })
    }
}

/// Renders one fixed camera of a model into `width × height` RGB frames.
pub struct Renderer {
    inner: MjRenderer,
    width: usize,
    height: usize,
}

impl Renderer {
    /// Builds an offscreen renderer for the named fixed camera.
    pub fn new(
        model: &MjModel,
        camera: &str,
        width: usize,
        height: usize,
    ) -> Result<Self, RenderError> {
        let cam_id = model
            .name_to_id(MjtObjBase::mjOBJ_CAMERA, camera)
            .ok_or_else(|| RenderError::NoCamera(camera.to_string()))?;
        let global = &model.vis().global;
        if (global.offwidth as usize) < width || (global.offheight as usize) < height {
            return Err(RenderError::BufferTooSmall { width, height });
        }
        let inner = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .num_visual_internal_geom(0)
            .camera(MjvCamera::new_fixed(cam_id))
            .build(model)
            .map_err(|e| match e {
                RendererError::GlutinError(g) => RenderError::NoContext(g.to_string()),
                other => RenderError::Other(other.to_string()),
            })?;
        Ok(Self {
            inner,
            width,
            height,
        })
    }

    /// Renders the current state of `data` (positions must be up to date: call after a step or
    /// `forward`).
    pub fn render<M: ModelType>(&mut self, data: &mut MjData<M>) -> Result<Frame, RenderError> {
        self.inner
            .sync_data(data)
            .map_err(|e| RenderError::Other(e.to_string()))?;
        self.inner
            .render()
            .map_err(|e| RenderError::Other(e.to_string()))?;
        let flat = self
            .inner
            .rgb_flat()
            .ok_or_else(|| RenderError::Other("RGB disabled".into()))?;
        // mujoco-rs has already flipped OpenGL's bottom-up rows: row 0 is the top of the image.
        let rgb = flat.to_vec();
        Ok(Frame {
            width: self.width,
            height: self.height,
            rgb,
        })
    }
}
