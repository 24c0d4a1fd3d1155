//! One module per subcommand of the `estimator` binary.

pub mod calibrate;
pub mod offline;
pub mod run;
pub mod score;

use anyhow::Context;
use estimator::{Camera, Target};
use std::path::Path;

/// The camera file given, or the embedded eye camera: every subcommand loads it this way.
pub fn load_camera(path: Option<&Path>) -> anyhow::Result<Camera> {
    match path {
        Some(p) => Camera::load(p).with_context(|| format!("camera {}", p.display())),
        None => Ok(Camera::default_eyecam()),
    }
}

/// The target file given, or the embedded thesis target.
pub fn load_target(path: Option<&Path>) -> anyhow::Result<Target> {
    match path {
        Some(p) => Target::load(p).with_context(|| format!("target {}", p.display())),
        None => Ok(Target::default_thesis()),
    }
}
