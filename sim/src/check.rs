//! The installation check behind `beed doctor`: compile the check scene, step it, render headless.

use crate::assets::CHECK_SCENE;
use crate::render::{Frame, RenderError, Renderer};
use mujoco_rs::prelude::*;
use std::time::Instant;

/// What the render check saw.
#[derive(Debug)]
pub struct RenderCheck {
    /// The rendered frame after the box has fallen.
    pub frame: Frame,
    /// Distinct colours in the frame (a blank frame has 1).
    pub colours: usize,
    /// Frames per second of `sync + render + read back` at 64×64, over 200 frames.
    pub frames_per_s: f64,
}

/// The check failed at one of its steps.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The MJCF did not compile.
    #[error("MuJoCo could not compile the check scene: {0}")]
    Model(String),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// Runs the check scene for 200 physics steps and renders it at 64×64.
pub fn render_check() -> Result<RenderCheck, CheckError> {
    let model =
        MjModel::from_xml_string(CHECK_SCENE).map_err(|e| CheckError::Model(e.to_string()))?;
    let mut data = model.make_data();
    for _ in 0..200 {
        data.step();
    }
    let mut renderer = Renderer::new(&model, "top", 64, 64)?;
    let frame = renderer.render(&mut data)?;
    let n = 200;
    let t = Instant::now();
    for _ in 0..n {
        renderer.render(&mut data)?;
    }
    let frames_per_s = n as f64 / t.elapsed().as_secs_f64();
    let colours = frame.distinct_colours();
    Ok(RenderCheck {
        frame,
        colours,
        frames_per_s,
    })
}
