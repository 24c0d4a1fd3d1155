//! What the thesis takes from the five red dots: where the target plane is in the image
//! (to locate the fringes), the altitude (eq. 2.23) and the yaw (eq. 2.24).
//!
//! The thesis assumes the image plane parallel to the target. Here the tilt is removed
//! exactly instead: the undistorted ray r of each dot is turned into the *yawed level*
//! frame Y (z straight down, `R_TC = R_TL Rz(yaw) R_YC`, `R_YC = Ry(roll) Rx(pitch)`),
//! where the target plane lies at depth h, so the dot's target point is `h (q.x, q.y) /
//! q.z`, `q = R_YC r`. Similar triangles then hold exactly at any tilt:
//!
//! - eq. 2.23, `s / h = r / f`: a side of physical length s spans `|m_a - m_b|` in
//!   levelled normalised coordinates m = (q.x, q.y) / q.z, so `h = s / |m_a - m_b|`,
//!   averaged over the four sides BC, CD, DE, EB;
//! - eq. 2.24, yaw: a target vector (dX, dY) is (dX, -dY) in the level frame L and
//!   `v_L = Rz(yaw) v_Y`, so `yaw = atan2(-dY, dX) - atan2(m.y, m.x)` for the levelled
//!   image of the side; averaged over EB and DC.
//!
//! With the tilt at zero these are the thesis's equations on undistorted pixels.

use crate::camera::Camera;
use crate::estimate::Reason;
use crate::fringe::PlaneMap;
use crate::pnp::fit_homography;
use crate::target::{LightId, Target};
use nalgebra::{Matrix3, Point2, Rotation3, Vector2, Vector3};

/// The red dots of one frame, undistorted, with the target plane's homography.
#[derive(Debug, Clone, Copy)]
pub struct Dots {
    /// Undistorted normalised rays (x, y, 1) in the camera frame, A..E.
    rays: [Vector3<f64>; 5],
    /// Light centres on the target, A..E.
    points: [Vector2<f64>; 5],
    /// Target plane (X, Y, 1) to normalised image coordinates, up to scale, signed so
    /// that points of the target in front of the camera map to a positive third row.
    homography: Matrix3<f64>,
    /// RMS distance of the dots from the homography's image of the lights, pixels.
    pub rms_px: f64,
}

/// Largest RMS misfit of the five dots to a plane homography (pixels) before the dots
/// are not taken as the target: a wrong label or a reflection.
pub const MAX_DOT_RMS_PX: f64 = 3.0;

impl Dots {
    /// From the distorted dot centroids A..E. `Err(FitFailed)` when they do not map to
    /// the target's light layout by a homography.
    pub fn new(
        camera: &Camera,
        target: &Target,
        lights: &[Point2<f64>; 5],
    ) -> Result<Dots, Reason> {
        if lights.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(Reason::FitFailed);
        }
        let rays = lights.map(|p| camera.pixel_ray(p));
        let points = target.light_positions();
        let image: Vec<Vector2<f64>> = rays.iter().map(|r| r.xy()).collect();
        let mut h = fit_homography(&points, &image).ok_or(Reason::FitFailed)?;
        let w = h * Vector3::new(points[1].x, points[1].y, 1.0);
        if w.z < 0.0 {
            h = -h;
        }
        let (fx, fy) = camera.focal();
        let mut ss = 0.0;
        for (p, r) in points.iter().zip(&rays) {
            let w = h * Vector3::new(p.x, p.y, 1.0);
            if w.z.is_nan() || w.z <= 0.0 {
                return Err(Reason::FitFailed);
            }
            let e = w.xy() / w.z - r.xy();
            ss += (e.x * fx).powi(2) + (e.y * fy).powi(2);
        }
        let rms_px = (ss / 5.0).sqrt();
        if rms_px.is_nan() || rms_px > MAX_DOT_RMS_PX {
            return Err(Reason::FitFailed);
        }
        Ok(Dots {
            rays,
            points,
            homography: h,
            rms_px,
        })
    }

    /// The target plane as the dots see it, for sampling the strips.
    pub fn plane_map<'a>(&self, camera: &'a Camera) -> HomographyMap<'a> {
        HomographyMap {
            camera,
            h: self.homography,
        }
    }

    /// The target point on the optical axis (the principal point's preimage), used by
    /// eqs. 2.21-2.22. `None` when the optical axis misses the plane.
    pub fn principal_target_point(&self) -> Option<Vector2<f64>> {
        let inv = self.homography.try_inverse()?;
        let p = inv * Vector3::new(0.0, 0.0, 1.0);
        // In front of the camera: the forward map of p must have a positive third row,
        // which for H p' ~ (0, 0, 1) means p.z has the sign making w.z > 0.
        let q = p.xy() / p.z;
        let w = self.homography * Vector3::new(q.x, q.y, 1.0);
        (w.z > 0.0 && q.x.is_finite() && q.y.is_finite()).then_some(q)
    }

    /// Levelled normalised coordinates of the dots for a camera tilt (roll, pitch).
    fn levelled(&self, roll: f64, pitch: f64) -> Option<[Vector2<f64>; 5]> {
        let r_yc = Rotation3::from_euler_angles(pitch, roll, 0.0); // Ry(roll) Rx(pitch)
        let mut out = [Vector2::zeros(); 5];
        for (o, r) in out.iter_mut().zip(&self.rays) {
            let q = r_yc * r;
            if q.z.is_nan() || q.z <= 1e-6 {
                return None;
            }
            *o = q.xy() / q.z;
        }
        Some(out)
    }

    /// Eq. 2.23 with the tilt removed: the altitude above the top layer from each of the
    /// four sides, as (mean, standard deviation of the four).
    pub fn altitude(&self, roll: f64, pitch: f64) -> Option<(f64, f64)> {
        let m = self.levelled(roll, pitch)?;
        use LightId::*;
        let sides = [(B, C), (C, D), (D, E), (E, B)];
        let hs = sides.map(|(a, b)| {
            let s = (self.points[a as usize] - self.points[b as usize]).norm();
            s / (m[a as usize] - m[b as usize]).norm()
        });
        let mean = hs.iter().sum::<f64>() / 4.0;
        let var = hs.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / 3.0;
        (mean.is_finite() && mean > 0.0).then_some((mean, var.sqrt()))
    }

    /// Eq. 2.24 with the tilt removed: yaw from EB and DC, radians in (-pi, pi].
    /// Also returns half the difference of the two sides' yaws (a spread).
    pub fn yaw(&self, roll: f64, pitch: f64) -> Option<(f64, f64)> {
        let m = self.levelled(roll, pitch)?;
        use LightId::*;
        let side = |from: LightId, to: LightId| {
            let d = self.points[to as usize] - self.points[from as usize];
            let e = m[to as usize] - m[from as usize];
            (-d.y).atan2(d.x) - e.y.atan2(e.x)
        };
        let (y1, y2) = (side(B, E), side(C, D));
        // Circular mean of the two.
        let (s, c) = (y1.sin() + y2.sin(), y1.cos() + y2.cos());
        let half = 0.5 * ((y1 - y2).sin()).asin().abs();
        (s.is_finite() && c.is_finite() && (s != 0.0 || c != 0.0)).then(|| (s.atan2(c), half))
    }
}

/// The target plane mapped by a homography to normalised coordinates, then through the
/// lens distortion to pixels.
#[derive(Debug, Clone, Copy)]
pub struct HomographyMap<'a> {
    camera: &'a Camera,
    h: Matrix3<f64>,
}

impl PlaneMap for HomographyMap<'_> {
    #[inline]
    fn to_pixel(&self, p: Vector2<f64>) -> Option<Point2<f64>> {
        let w = self.h * Vector3::new(p.x, p.y, 1.0);
        if w.z.is_nan() || w.z <= 1e-12 {
            return None;
        }
        Some(self.camera.normalized_to_pixel(w.xy() / w.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;

    fn dots_for(pose: &Pose) -> (Camera, Target, Dots) {
        let camera = Camera::default_eyecam();
        let target = Target::default_thesis();
        let px = target.light_positions().map(|p| {
            camera
                .project(&pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0)))
                .unwrap()
        });
        let dots = Dots::new(&camera, &target, &px).unwrap();
        (camera, target, dots)
    }

    #[test]
    fn altitude_and_yaw_are_exact_for_the_true_tilt() {
        for (p, r, pi, y) in [
            (Vector3::new(0.1, 0.14, 0.5), 0.0, 0.0, 0.0),
            (Vector3::new(0.2, 0.05, 0.35), 0.45, -0.3, 0.6),
            (Vector3::new(-0.05, 0.2, 0.85), -0.2, 0.5, -2.0),
        ] {
            let pose = Pose::from_rpy(p, r, pi, y);
            let (_, _, dots) = dots_for(&pose);
            let (h, spread) = dots.altitude(r, pi).unwrap();
            assert!((h - p.z).abs() < 1e-9 && spread < 1e-9, "{h} vs {}", p.z);
            let (yaw, half) = dots.yaw(r, pi).unwrap();
            assert!((yaw - y).abs() < 1e-9 && half < 1e-9, "{yaw} vs {y}");
            // The optical axis meets the plane where the pose says.
            let axis = pose.camera_to_target_dir(&Vector3::new(0.0, 0.0, 1.0));
            let hit = p + axis * (-p.z / axis.z);
            let got = dots.principal_target_point().unwrap();
            assert!((got - hit.xy()).norm() < 1e-9);
        }
    }

    #[test]
    fn level_assumption_is_the_thesis_small_angle_error() {
        // At 5 degrees of roll, the untilted eq. 2.23 is off by well under 1 % and the
        // levelled one is exact: the correction matters, but is small.
        let pose = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.087, 0.0, 0.0);
        let (_, _, dots) = dots_for(&pose);
        let (h0, _) = dots.altitude(0.0, 0.0).unwrap();
        assert!((h0 - 0.5).abs() > 1e-4 && (h0 - 0.5).abs() < 0.01, "{h0}");
    }

    #[test]
    fn scrambled_dots_are_refused() {
        let pose = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.0, 0.0, 0.0);
        let camera = Camera::default_eyecam();
        let target = Target::default_thesis();
        let mut px = target.light_positions().map(|p| {
            camera
                .project(&pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0)))
                .unwrap()
        });
        px.swap(0, 3);
        assert_eq!(
            Dots::new(&camera, &target, &px).err(),
            Some(Reason::FitFailed)
        );
        px[0] = Point2::new(f64::NAN, 1.0);
        assert_eq!(
            Dots::new(&camera, &target, &px).err(),
            Some(Reason::FitFailed)
        );
    }
}
