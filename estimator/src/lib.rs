//! Moire-target pose estimation, as a pure library: pixels and calibration in, the
//! camera's pose in the target frame (with its quality) out. It knows nothing of
//! shared memory or files beyond the calibration formats.
//!
//! Modules, one job each:
//! - [`camera`]: intrinsics and plumb_bob distortion; ROS and OpenCV YAML loaders.
//! - [`target`]: the target file: lights, grating strips, layer stack (exact refraction).
//! - [`pose`]: camera pose in the target frame; roll/pitch/yaw of the conventions.
//! - [`image`]: borrowed and owned RGB8 frames.
//! - [`estimate`]: what a frame yields: a [`estimate::Fix`] or a [`estimate::Reason`].
//! - [`observation`]: one frame after the light stage, the input of the fringe solvers.

pub mod camera;
pub mod estimate;
pub mod observation;
pub mod image;
pub mod pose;
pub mod target;

pub use camera::Camera;
pub use estimate::{Estimate, Fix, IntegerSource, Method, Reason, Uncertainty};
pub use image::{RgbFrame, RgbImage};
pub use observation::Observation;
pub use pose::Pose;
pub use target::{Axis, Grating, LightId, Pitch, Target};
