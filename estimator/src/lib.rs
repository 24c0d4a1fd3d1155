//! Moire-target pose estimation, as a pure library: pixels and calibration in, the
//! camera's pose in the target frame (with its quality) out. It knows nothing of
//! shared memory or files beyond the calibration formats.
//!
//! Modules, one job each:
//! - [`calibrate`]: per-strip k and phase offset from frames at known poses (thesis 3.3).
//! - [`camera`]: intrinsics and plumb_bob distortion; ROS and OpenCV YAML loaders.
//! - [`target`]: the target file: lights, grating strips, layer stack (exact refraction).
//! - [`pose`]: camera pose in the target frame; roll/pitch/yaw of the conventions.
//! - [`image`]: borrowed and owned RGB8 frames.
//! - [`estimate`]: what a frame yields: a [`estimate::Fix`] or a [`estimate::Reason`].
//! - [`observation`]: one frame after the light stage, the input of the fringe solvers.
//! - [`motion`]: the camera's motion within a rolling-shutter frame, from the track.
//! - [`light`]: red-light detection, A..E labelling, sub-pixel centroids.
//! - [`moire`]: the `moire` method: joint exact fit of lights and fringe phases, integers, re-acquisition.
//! - [`pnp`]: camera pose from the lights (homography + Levenberg-Marquardt; LM helper).
//! - [`records`]: frame PNGs, truth CSV and pose CSV of the conventions.
//! - [`pipeline`]: `Estimator`: frame checks, light stage, lights pose, method dispatch.
//! - [`score`]: pose files against truth: the thesis's error table, slips, counts.
//! - [`fringe`]: strip sampling in target coordinates, exact moire phase model, single-bin phase fit.
//! - [`thesis`]: the `thesis` method (Tournier 2006, chapters 2-3): `ThesisSolver`.

pub mod calibrate;
pub mod camera;
pub mod estimate;
pub mod fringe;
pub mod image;
pub mod light;
pub mod moire;
pub mod motion;
pub mod observation;
pub mod pipeline;
pub mod pnp;
pub mod pose;
pub mod records;
pub mod score;
pub mod target;
pub mod thesis;

pub use camera::Camera;
pub use estimate::{Estimate, Fix, IntegerSource, Method, Reason, Uncertainty};
pub use image::{RgbFrame, RgbImage};
pub use light::{find_lights, LightFinder, LightSet};
pub use moire::MoireSolver;
pub use observation::Observation;
pub use pipeline::{Estimator, EstimatorOptions};
pub use pnp::PnpFit;
pub use pose::Pose;
pub use target::{Axis, Grating, LightId, Pitch, Target};
pub use thesis::ThesisSolver;
