//! When each row of a frame sees the scene: rolling shutter and motion blur.
//!
//! The conventions ("Time of a frame"): a rolling-shutter camera reads its rows one
//! after another, so row r of H (0 at the top) is exposed centred on
//! `t + (r - (H - 1) / 2) * readout / H`, for the exposure time. A frame's `t`, its
//! truth and the pose the estimator reports are therefore those of the middle row. A
//! readout of 0 is a global shutter (every row at `t`); an exposure of 0 an instant.
//!
//! Motion blur is light adding up on the sensor while the shutter is open: a row's
//! linear value is the mean of the scene over its exposure window. The window is
//! sampled at K instants, the midpoints of K equal slices (a box filter: a sensor
//! row integrates with equal weight from reset to read). K is chosen per frame from
//! the motion itself ([`Shutter::sub_exposures`]): enough instants that the image
//! moves at most [`MAX_STEP_PX`] between two of them, so the sum looks like a smear
//! rather than K ghosts (the 4 x 4 supersampling and the 0.55 px lens blur hide
//! steps that small), and at most [`MAX_SUB_EXPOSURES`] (a frame costs K still
//! renders; beyond 16 the steps exceed 0.25 px only for smears over 4 px, where
//! the ghosts are lost in the smear anyway).

use super::RenderError;
use estimator::{Camera, Pose};
use nalgebra::{Point2, Vector3};

/// Largest readout and exposure time accepted, s: a camera reading its frame over
/// more than 0.2 s is not one a vehicle lands with.
pub const MAX_TIME_S: f64 = 0.2;

/// Most instants a row's exposure is sampled at.
pub const MAX_SUB_EXPOSURES: usize = 16;

/// Largest image motion between two sampled instants of an exposure, px.
pub const MAX_STEP_PX: f64 = 0.25;

/// The camera's shutter timing, in seconds (a property of the camera, like its
/// calibration).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Shutter {
    /// Time from the first row's exposure centre to one past the last row's: row r
    /// is centred `(r - (H - 1) / 2) * readout / H` after the frame's time. 0: global.
    pub readout_s: f64,
    /// How long each row collects light. 0: an instant, no motion blur.
    pub exposure_s: f64,
}

impl Shutter {
    /// Every row exposed together, for an instant: the frame is the scene at `t`.
    pub const GLOBAL: Shutter = Shutter {
        readout_s: 0.0,
        exposure_s: 0.0,
    };

    /// A validated shutter; errors name the key (`readout`, `exposure`).
    pub fn new(readout_s: f64, exposure_s: f64) -> Result<Shutter, RenderError> {
        let s = Shutter {
            readout_s,
            exposure_s,
        };
        s.validate()?;
        Ok(s)
    }

    /// Both times finite, 0 ..= [`MAX_TIME_S`].
    pub fn validate(&self) -> Result<(), RenderError> {
        for (key, v) in [("readout", self.readout_s), ("exposure", self.exposure_s)] {
            if !(v.is_finite() && (0.0..=MAX_TIME_S).contains(&v)) {
                return Err(RenderError::Shutter {
                    key,
                    problem: format!("must be 0 to {MAX_TIME_S} s, got {v}"),
                });
            }
        }
        Ok(())
    }

    /// False only for [`Shutter::GLOBAL`]: otherwise a frame depends on how the camera
    /// moves during it, not only on the pose at `t`.
    pub fn needs_motion(&self) -> bool {
        self.readout_s > 0.0 || self.exposure_s > 0.0
    }

    /// Offset from the frame's time of the centre of row `row`'s exposure, s, in a
    /// frame of `height` rows. `row` may be fractional (a pixel corner's row).
    pub fn row_offset_s(&self, row: f64, height: usize) -> f64 {
        let h = height.max(1) as f64;
        (row - 0.5 * (h - 1.0)) * self.readout_s / h
    }

    /// Offset of sampled instant `k` of `count` from the centre of a row's exposure,
    /// s: the midpoint of the k-th of `count` equal slices of the window.
    pub fn sub_exposure_offset_s(&self, k: usize, count: usize) -> f64 {
        let count = count.max(1) as f64;
        ((k as f64 + 0.5) / count - 0.5) * self.exposure_s
    }

    /// How many instants each row's exposure is sampled at, for a camera moving as
    /// `pose_at` (offset from the frame's time, s) says.
    ///
    /// 1 without exposure. Otherwise the image path over the exposure is measured at
    /// the ends and middle of the top, middle and bottom rows: the point of the target
    /// top (z = 0) the pixel sees at the window's start is projected at its middle
    /// and end. The target top is the nearest surface, so it moves most under
    /// translation; rotation moves the image edges most; one probe per row end covers
    /// both. A window is at most 0.2 s of a vehicle's smooth motion, so the two-leg
    /// path bounds the motion within it. K = path / [`MAX_STEP_PX`], rounded up, in
    /// 1 ..= [`MAX_SUB_EXPOSURES`]; a pose that cannot be projected takes the most.
    pub fn sub_exposures(&self, camera: &Camera, pose_at: &dyn Fn(f64) -> Pose) -> usize {
        if self.exposure_s <= 0.0 {
            return 1;
        }
        let (w, h) = (camera.width() as f64, camera.height() as usize);
        let half = 0.5 * self.exposure_s;
        let mut path = 0.0f64;
        for row in [0.0, 0.5 * (h as f64 - 1.0), h as f64 - 1.0] {
            let t = self.row_offset_s(row, h);
            let poses = [pose_at(t - half), pose_at(t), pose_at(t + half)];
            for u in [0.0, 0.5 * (w - 1.0), w - 1.0] {
                let px = Point2::new(u, row);
                match image_path(camera, &poses, px) {
                    Some(d) => path = path.max(d),
                    None => return MAX_SUB_EXPOSURES,
                }
            }
        }
        let k = (path / MAX_STEP_PX).ceil();
        if k.is_finite() {
            (k as usize).clamp(1, MAX_SUB_EXPOSURES)
        } else {
            MAX_SUB_EXPOSURES
        }
    }
}

/// Pixels the scene point seen at `px` from `poses[0]` travels through `poses[1]` to
/// `poses[2]`.
fn image_path(camera: &Camera, poses: &[Pose; 3], px: Point2<f64>) -> Option<f64> {
    let start = &poses[0];
    let d = start.camera_to_target_dir(&camera.pixel_ray(px));
    let c = start.position;
    // The target top, or (a ray at or above the horizon) a point 1 m out.
    let point = if d.z < -1e-9 && c.z > 0.0 {
        c + d * (-c.z / d.z)
    } else {
        c + d.normalize()
    };
    let seen = |p: &Pose| -> Option<Point2<f64>> {
        let q: Vector3<f64> = p.target_to_camera(&point);
        camera
            .project(&q)
            .filter(|s| s.x.is_finite() && s.y.is_finite())
    };
    let (a, b) = (seen(&poses[1])?, seen(&poses[2])?);
    let d = (a - px).norm() + (b - a).norm();
    d.is_finite().then_some(d)
}

impl std::fmt::Display for Shutter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ms = |s: f64| s * 1e3;
        if self.readout_s > 0.0 {
            write!(f, "rolling, readout {:.1} ms", ms(self.readout_s))?;
        } else {
            write!(f, "global")?;
        }
        if self.exposure_s > 0.0 {
            write!(f, ", exposure {:.1} ms", ms(self.exposure_s))
        } else {
            write!(f, ", instant exposure")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_follow_the_conventions_timing() {
        let s = Shutter::new(0.030, 0.004).unwrap();
        // The middle of 480 rows (between 239 and 240) is the frame's time.
        assert!(s.row_offset_s(239.5, 480).abs() < 1e-15);
        assert!((s.row_offset_s(0.0, 480) + 239.5 * 0.030 / 480.0).abs() < 1e-15);
        assert!((s.row_offset_s(479.0, 480) - 239.5 * 0.030 / 480.0).abs() < 1e-15);
        assert_eq!(Shutter::GLOBAL.row_offset_s(0.0, 480), 0.0);
        let offsets: Vec<f64> = (0..4).map(|k| s.sub_exposure_offset_s(k, 4)).collect();
        assert!((offsets[0] + 0.0015).abs() < 1e-15 && (offsets[3] - 0.0015).abs() < 1e-15);
        assert_eq!(s.sub_exposure_offset_s(0, 1), 0.0);
        assert!(!Shutter::GLOBAL.needs_motion() && s.needs_motion());
        assert_eq!(s.to_string(), "rolling, readout 30.0 ms, exposure 4.0 ms");
    }

    #[test]
    fn bad_times_are_errors_naming_the_key() {
        for (r, e, key) in [
            (-0.001, 0.0, "readout"),
            (f64::NAN, 0.0, "readout"),
            (0.0, 0.3, "exposure"),
            (0.01, f64::INFINITY, "exposure"),
        ] {
            let err = Shutter::new(r, e).unwrap_err().to_string();
            assert!(err.contains(&format!("`{key}`")), "{err}");
        }
        assert!(Shutter::new(0.2, 0.2).is_ok());
    }
}
