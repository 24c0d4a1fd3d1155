//! What the light stage hands the fringe stage for one frame.

use crate::image::RgbImage;
use crate::motion::RowMotion;
use crate::pose::Pose;
use nalgebra::Point2;

/// One frame after the red lights were found, labelled and fitted: the input of the
/// fringe solvers (`thesis`, `moire`), which own the camera and target they were built with.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The frame itself.
    pub image: RgbImage<'a>,
    /// Light centroids in the distorted image, pixels, in A, B, C, D, E order.
    pub lights: [Point2<f64>; 5],
    /// The light (0..5 = A..E) cut by the image border, if one is: its entry in
    /// `lights` is not a measurement.
    pub cut: Option<usize>,
    /// The pose fitted to the lights alone (perspective-n-point; the whole ones).
    pub lights_pose: Pose,
    /// RMS reprojection error of that fit, pixels.
    pub lights_rms_px: f64,
    /// Capture time of the frame, ns (for frame-to-frame unwrapping and prediction).
    pub t_ns: u64,
    /// A rolling shutter's motion over the frame, when the camera has one and the
    /// track gives it: `lights` are already moved to the middle row's time, the
    /// fringe windows are moved by the solver.
    pub motion: Option<RowMotion>,
}
