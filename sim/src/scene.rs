//! Composes a scene's MJCF from the shared tabletop template and filled fragments.
//!
//! A fragment file is split into sections by marker lines (`<!-- @worldbody -->`,
//! `<!-- @contact -->`, `<!-- @equality -->`, `<!-- @actuator -->`); `{{KEY}}` placeholders are
//! filled from a list of values. Every domain composes the same gripper and table this way, so
//! no domain carries its own copy of them.

use crate::assets::{GRIPPER, TABLETOP};

/// The sections a fragment can add to, in template order.
const SECTIONS: [&str; 4] = ["WORLDBODY", "CONTACT", "EQUALITY", "ACTUATOR"];

/// Replaces every `{{KEY}}` in `template`; panics on a placeholder left unfilled, since that is
/// a bug in a fragment shipped with the crate, not a user error.
pub(crate) fn fill(template: &str, values: &[(&str, String)]) -> String {
    let mut out = template.to_string();
    for (key, value) in values {
        out = out.replace(&format!("{{{{{key}}}}}"), value);
    }
    if let Some(at) = out.find("{{") {
        let end = out[at..].find("}}").map_or(out.len(), |e| at + e + 2);
        panic!("unfilled placeholder {} in a sim fragment", &out[at..end]);
    }
    out
}

/// Formats a float for MJCF with enough digits for millimetre geometry.
pub(crate) fn num(v: f64) -> String {
    format!("{v:.4}")
}

/// A scene under construction: the text of each section.
#[derive(Default)]
pub(crate) struct SceneBuilder {
    sections: [String; 4],
}

impl SceneBuilder {
    /// Starts a scene with the gripper at `gripper` (hand origin = between the fingertips).
    pub(crate) fn new(gripper: [f64; 3]) -> Self {
        let mut s = Self::default();
        s.add(
            GRIPPER,
            &[
                ("X", num(gripper[0])),
                ("Y", num(gripper[1])),
                ("Z", num(gripper[2])),
            ],
        );
        s
    }

    /// Fills a fragment and appends each of its sections.
    pub(crate) fn add(&mut self, fragment: &str, values: &[(&str, String)]) -> &mut Self {
        let filled = fill(fragment, values);
        let mut current: Option<usize> = None;
        for line in filled.lines() {
            let trimmed = line.trim();
            if let Some(name) = trimmed
                .strip_prefix("<!-- @")
                .and_then(|r| r.strip_suffix(" -->"))
            {
                let upper = name.to_ascii_uppercase();
                current = SECTIONS.iter().position(|s| *s == upper);
                assert!(current.is_some(), "unknown fragment section @{name}");
                continue;
            }
            if let Some(i) = current {
                self.sections[i].push_str(line);
                self.sections[i].push('\n');
            }
        }
        self
    }

    /// The complete MJCF for a model named `model` rendering `width × height` images.
    pub(crate) fn build(&self, model: &str, timestep: f64, width: u32, height: u32) -> String {
        let mut values = vec![
            ("MODEL", model.to_string()),
            ("TIMESTEP", format!("{timestep}")),
            ("WIDTH", width.to_string()),
            ("HEIGHT", height.to_string()),
        ];
        for (name, text) in SECTIONS.iter().zip(&self.sections) {
            values.push((name, text.trim_end().to_string()));
        }
        fill(TABLETOP, &values)
    }
}
