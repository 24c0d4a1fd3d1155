//! Camera pose from the five lights (perspective-n-point on a plane).
//!
//! The lights lie on the target plane Z = 0, so their undistorted normalised image
//! coordinates are a homography of their target coordinates: H ~ [r1 r2 t] (target to
//! camera). A direct linear fit of H gives a starting pose in closed form; a
//! Levenberg-Marquardt fit over the 6 degrees of freedom then minimises the reprojection
//! error in the distorted image, where the centroids were measured and their noise is
//! roughly uniform. Its normal matrix gives the pose covariance.

pub mod lm;

use crate::camera::Camera;
use crate::estimate::Uncertainty;
use crate::pose::Pose;
use lm::{LeastSquares, LmOptions};
use nalgebra::{
    DMatrix, DVector, Matrix2x3, Matrix3, Point2, Rotation3, SMatrix, UnitQuaternion, Vector2,
    Vector3,
};

/// A pose fitted to image points of known target points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpFit {
    /// The camera's pose in the target frame.
    pub pose: Pose,
    /// RMS reprojection error, distorted pixels.
    pub rms_px: f64,
    /// Largest single reprojection error, pixels.
    pub max_px: f64,
    /// One-sigma uncertainty of the pose (position, roll/pitch/yaw).
    pub uncertainty: Option<Uncertainty>,
    pub iterations: usize,
}

/// Centroid noise assumed when the residuals themselves are too few to say (pixels).
pub const CENTROID_SIGMA_FLOOR_PX: f64 = 0.05;

/// Target-to-camera transform x_c = R X + t (the fit's own parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extrinsics {
    pub rotation: Rotation3<f64>,
    pub translation: Vector3<f64>,
}

impl Extrinsics {
    /// The camera pose in the target frame: R_TC = R^T, position = -R^T t.
    pub fn to_pose(&self) -> Pose {
        let r_tc = self.rotation.inverse();
        Pose::new(
            -(r_tc * self.translation),
            UnitQuaternion::from_rotation_matrix(&r_tc),
        )
    }
    pub fn from_pose(pose: &Pose) -> Extrinsics {
        let r = pose.rotation.inverse().to_rotation_matrix();
        Extrinsics {
            rotation: r,
            translation: -(r * pose.position),
        }
    }
}

/// Homography from target-plane points to normalised image points by the direct linear
/// transform (Hartley-normalised), at least 4 points. `None` when degenerate.
pub fn fit_homography(world: &[Vector2<f64>], image: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = world.len();
    if n < 4 || image.len() != n {
        return None;
    }
    let (tw, _) = similarity(world)?;
    let (ti, ti_inv) = similarity(image)?;
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for k in 0..n {
        let w = tw * Vector3::new(world[k].x, world[k].y, 1.0);
        let i = ti * Vector3::new(image[k].x, image[k].y, 1.0);
        let (x, y) = (w.x, w.y);
        let (u, v) = (i.x, i.y);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (r, row) in rows.iter().enumerate() {
            for (c, val) in row.iter().enumerate() {
                a[(2 * k + r, c)] = *val;
            }
        }
    }
    // The null vector of A: the eigenvector of A^T A with the smallest eigenvalue.
    let ata = a.tr_mul(&a);
    let eig = nalgebra::SymmetricEigen::new(ata);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = ti_inv * hn * tw;
    if hm.iter().any(|v| !v.is_finite()) || hm.norm() == 0.0 {
        return None;
    }
    Some(hm)
}

/// Hartley normalisation: centre on the centroid, scale to mean distance sqrt(2).
fn similarity(p: &[Vector2<f64>]) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    let c = p.iter().sum::<Vector2<f64>>() / p.len() as f64;
    let d = p.iter().map(|q| (q - c).norm()).sum::<f64>() / p.len() as f64;
    if !(d > 1e-12 && d.is_finite()) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / d;
    let t = Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0);
    let ti = Matrix3::new(1.0 / s, 0.0, c.x, 0.0, 1.0 / s, c.y, 0.0, 0.0, 1.0);
    Some((t, ti))
}

/// The target-to-camera transform of a plane homography H ~ [r1 r2 t] (normalised
/// coordinates), with the plane in front of the camera.
pub fn pose_from_homography(h: &Matrix3<f64>) -> Option<Extrinsics> {
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let scale = 0.5 * (h1.norm() + h2.norm());
    if scale.is_nan() || scale <= 0.0 {
        return None;
    }
    let sign = if h3.z < 0.0 { -1.0 } else { 1.0 };
    let r1 = h1 * (sign / scale);
    let r2 = h2 * (sign / scale);
    let t = h3 * (sign / scale);
    let r3 = r1.cross(&r2);
    let m = Matrix3::from_columns(&[r1, r2, r3]);
    // Nearest rotation (polar decomposition).
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    if t.iter().any(|v| !v.is_finite()) || t.z <= 0.0 {
        return None;
    }
    Some(Extrinsics {
        rotation: Rotation3::from_matrix_unchecked(r),
        translation: t,
    })
}

/// Reprojection of target points, residuals in distorted pixels.
struct Reprojection<'a> {
    camera: &'a Camera,
    world: &'a [Vector3<f64>],
    pixels: &'a [Point2<f64>],
}

impl LeastSquares for Reprojection<'_> {
    type Params = Extrinsics;
    fn dims(&self) -> (usize, usize) {
        (2 * self.world.len(), 6)
    }
    fn evaluate(&self, p: &Extrinsics, r: &mut DVector<f64>, j: &mut DMatrix<f64>) -> bool {
        for (k, (w, px)) in self.world.iter().zip(self.pixels).enumerate() {
            let rw = p.rotation * w;
            let xc = rw + p.translation;
            if xc.z <= 1e-6 {
                return false;
            }
            let n = Vector2::new(xc.x / xc.z, xc.y / xc.z);
            let proj = self.camera.normalized_to_pixel(n);
            r[2 * k] = proj.x - px.x;
            r[2 * k + 1] = proj.y - px.y;
            let dn = Matrix2x3::new(
                1.0 / xc.z,
                0.0,
                -xc.x / (xc.z * xc.z),
                0.0,
                1.0 / xc.z,
                -xc.y / (xc.z * xc.z),
            );
            let jp = self.camera.pixel_jacobian(n) * dn;
            // Step: rotation exp([w]) R (left), translation t + dt; d xc/dw = -[R X]x.
            let jw = jp * (-rw.cross_matrix());
            for c in 0..3 {
                j[(2 * k, c)] = jw[(0, c)];
                j[(2 * k + 1, c)] = jw[(1, c)];
                j[(2 * k, 3 + c)] = jp[(0, c)];
                j[(2 * k + 1, 3 + c)] = jp[(1, c)];
            }
        }
        true
    }
    fn retract(&self, p: &Extrinsics, s: &DVector<f64>) -> Extrinsics {
        let w = Vector3::new(s[0], s[1], s[2]);
        Extrinsics {
            rotation: Rotation3::new(w) * p.rotation,
            translation: p.translation + Vector3::new(s[3], s[4], s[5]),
        }
    }
}

/// Fits the camera pose to image points (distorted pixels) of points on the target
/// plane Z = 0: homography start, then Levenberg-Marquardt. At least 4 points.
pub fn solve_planar(
    camera: &Camera,
    world: &[Vector2<f64>],
    pixels: &[Point2<f64>],
) -> Option<PnpFit> {
    if world.len() < 4 || world.len() != pixels.len() {
        return None;
    }
    let normalized: Vec<Vector2<f64>> = pixels
        .iter()
        .map(|p| camera.pixel_to_normalized(*p))
        .collect();
    let h = fit_homography(world, &normalized)?;
    let start = pose_from_homography(&h)?;
    let world3: Vec<Vector3<f64>> = world.iter().map(|w| Vector3::new(w.x, w.y, 0.0)).collect();
    refine(camera, &world3, pixels, start)
}

/// Levenberg-Marquardt refinement of a pose over 3-D target points (distorted pixels).
pub fn refine(
    camera: &Camera,
    world: &[Vector3<f64>],
    pixels: &[Point2<f64>],
    start: Extrinsics,
) -> Option<PnpFit> {
    let problem = Reprojection {
        camera,
        world,
        pixels,
    };
    let fit = lm::solve(&problem, start, &LmOptions::default());
    if !fit.valid {
        return None;
    }
    let m = fit.residuals.len();
    let max_px = (0..m / 2)
        .map(|k| (fit.residuals[2 * k].powi(2) + fit.residuals[2 * k + 1].powi(2)).sqrt())
        .fold(0.0, f64::max);
    let pose = fit.params.to_pose();
    if !pose.is_finite() {
        return None;
    }
    let dof = m.saturating_sub(6).max(1) as f64;
    let sigma = (fit.sum_squares() / dof)
        .sqrt()
        .max(CENTROID_SIGMA_FLOOR_PX);
    let uncertainty = covariance_to_uncertainty(&fit.params, &fit.normal, sigma);
    Some(PnpFit {
        pose,
        rms_px: fit.rms(),
        max_px,
        uncertainty,
        iterations: fit.iterations,
    })
}

/// Propagates the step covariance sigma^2 (J^T J)^-1 to position and roll/pitch/yaw
/// sigmas, through a numerical Jacobian of the pose outputs.
fn covariance_to_uncertainty(
    p: &Extrinsics,
    normal: &DMatrix<f64>,
    sigma: f64,
) -> Option<Uncertainty> {
    let cov = normal.clone().try_inverse()? * (sigma * sigma);
    let outputs = |e: &Extrinsics| {
        let pose = e.to_pose();
        let (r, pi, y) = pose.rpy();
        [pose.position.x, pose.position.y, pose.position.z, r, pi, y]
    };
    let base = outputs(p);
    let mut g = SMatrix::<f64, 6, 6>::zeros();
    let eps = 1e-7;
    for c in 0..6 {
        let mut s = DVector::zeros(6);
        s[c] = eps;
        let w = Vector3::new(s[0], s[1], s[2]);
        let e = Extrinsics {
            rotation: Rotation3::new(w) * p.rotation,
            translation: p.translation + Vector3::new(s[3], s[4], s[5]),
        };
        let o = outputs(&e);
        for r in 0..6 {
            let mut d = o[r] - base[r];
            if r >= 3 {
                d = wrap_angle(d);
            }
            g[(r, c)] = d / eps;
        }
    }
    let cov6 = SMatrix::<f64, 6, 6>::from_fn(|r, c| cov[(r, c)]);
    let out = g * cov6 * g.transpose();
    let sd = |i: usize| out[(i, i)].max(0.0).sqrt();
    let u = Uncertainty {
        position: [sd(0), sd(1), sd(2)],
        attitude: [sd(3), sd(4), sd(5)],
    };
    (u.position.iter().chain(&u.attitude).all(|v| v.is_finite())).then_some(u)
}

/// Wraps an angle difference into [-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a - two_pi * (a / two_pi).round();
    if w.is_finite() {
        w
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::target::Target;

    fn project_all(camera: &Camera, pose: &Pose, world: &[Vector2<f64>]) -> Vec<Point2<f64>> {
        world
            .iter()
            .map(|w| {
                camera
                    .project(&pose.target_to_camera(&Vector3::new(w.x, w.y, 0.0)))
                    .unwrap()
            })
            .collect()
    }

    #[test]
    fn recovers_exact_poses() {
        let camera = Camera::default_eyecam();
        let world = Target::default_thesis().light_positions();
        for &(x, y, z, r, p, yaw) in &[
            (0.1075, 0.1397, 0.6, 0.0, 0.0, 0.0),
            (0.05, 0.2, 0.35, 0.08, -0.05, 0.4),
            (0.2, 0.1, 0.9, -0.1, 0.15, -2.5),
            (0.1, 0.14, 0.5, 0.5, 0.0, 3.1),
        ] {
            let truth = Pose::from_rpy(Vector3::new(x, y, z), r, p, yaw);
            let px = project_all(&camera, &truth, &world);
            let fit = solve_planar(&camera, &world, &px).expect("fit");
            assert!(
                (fit.pose.position - truth.position).norm() < 1e-7,
                "{fit:?}"
            );
            assert!(fit.pose.angle_to(&truth) < 1e-7);
            assert!(fit.rms_px < 1e-6);
        }
    }

    #[test]
    fn degenerate_input_is_refused() {
        let camera = Camera::default_eyecam();
        let world = Target::default_thesis().light_positions();
        let same = [Point2::new(100.0, 100.0); 5];
        assert!(solve_planar(&camera, &world, &same).is_none_or(|f| f.rms_px > 1.0));
        assert!(solve_planar(&camera, &world[..3], &same[..3]).is_none());
    }

    #[test]
    fn wraps_angles() {
        // 3 pi is the half turn: +-pi are the same angle.
        assert!(
            (wrap_angle(3.0 * std::f64::consts::PI).abs() - std::f64::consts::PI).abs() < 1e-12
        );
        assert!((wrap_angle(6.2) - (6.2 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
        assert!((wrap_angle(-0.1 - 2.0 * std::f64::consts::PI) + 0.1).abs() < 1e-12);
    }
}
