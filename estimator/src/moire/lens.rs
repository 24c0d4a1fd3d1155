//! The lens as four fit parameters: offsets from a base camera (relative focal length,
//! principal point u and v in pixels, radial k1), and their analytic derivatives.
//!
//! Why these four: they are what a camera file "a percent off" gets wrong, and what one
//! view of the target can tell apart. The focal length is fixed by the fringes' phase
//! gradient across the image (the moire images at f k L / d pixels a period, whatever
//! the height) against the lights; k1 by how that gradient bends towards the corners;
//! the principal point mostly trades with the attitude (a shifted centre is a rotated
//! camera), which is why angles inherit its error and positions do not.

use crate::camera::{Camera, Distortion};
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Point2, Vector2, Vector4};

/// One-sigma of each lens offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensSigma {
    /// Relative focal length (fx and fy scaled together).
    pub focal: f64,
    /// Principal point, px (u and v alike).
    pub centre_px: f64,
    /// Radial k1 (absolute).
    pub k1: f64,
}

impl LensSigma {
    /// The diagonal information matrix of these sigmas.
    pub fn information(&self) -> Matrix4<f64> {
        let s = [self.focal, self.centre_px, self.centre_px, self.k1];
        Matrix4::from_diagonal(&Vector4::from_fn(|i, _| 1.0 / (s[i] * s[i]).max(1e-300)))
    }
    /// The diagonal covariance of these sigmas.
    pub fn covariance(&self) -> Matrix4<f64> {
        let s = [self.focal, self.centre_px, self.centre_px, self.k1];
        Matrix4::from_diagonal(&Vector4::from_fn(|i, _| s[i] * s[i]))
    }
}

/// A Gaussian belief on the lens offsets (relative to the fit's base camera).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensPrior {
    pub mean: Vector4<f64>,
    pub information: Matrix4<f64>,
}

/// The base camera with lens offsets applied; `None` if the result is not a camera.
pub fn with_offsets(base: &Camera, o: &Vector4<f64>) -> Option<Camera> {
    if o == &Vector4::zeros() {
        return Some(base.clone());
    }
    let (fx, fy) = base.focal();
    let (cu, cv) = base.principal_point();
    let d = base.distortion();
    let s = 1.0 + o[0];
    base.with_intrinsics(
        (fx * s, fy * s),
        (cu + o[1], cv + o[2]),
        Distortion {
            k1: d.k1 + o[3],
            ..d
        },
    )
    .ok()
}

/// d(normalised ray) / d(offsets) of a fixed pixel seen through `camera` (whose own
/// offsets give it focal scale `scale` = 1 + focal offset): the undistortion of
/// `((u - cu) / fx, (v - cv) / fy)`, differentiated through the distortion model.
pub fn ray_derivative(camera: &Camera, scale: f64, n: Vector2<f64>) -> Option<Matrix2x4<f64>> {
    let (fx, fy) = camera.focal();
    let d = camera.distortion();
    let xd = d.apply(n);
    let inv: Matrix2<f64> = d.jacobian(n).try_inverse()?;
    let r2 = n.norm_squared();
    let mut m = Matrix2x4::zeros();
    // Focal: x_d = (u - c) / (f0 (1 + s)), so dx_d/ds = -x_d / (1 + s).
    m.set_column(0, &(inv * (-xd / scale)));
    m.set_column(1, &(inv * Vector2::new(-1.0 / fx, 0.0)));
    m.set_column(2, &(inv * Vector2::new(0.0, -1.0 / fy)));
    // k1: D(n) = x_d held, dD/dk1 = n r^2.
    m.set_column(3, &(inv * (-n * r2)));
    Some(m)
}

/// d(pixel) / d(offsets) of a fixed normalised point projected through `camera`.
pub fn pixel_derivative(
    camera: &Camera,
    scale: f64,
    n: Vector2<f64>,
    px: Point2<f64>,
) -> Matrix2x4<f64> {
    let (fx, fy) = camera.focal();
    let (cu, cv) = camera.principal_point();
    let r2 = n.norm_squared();
    Matrix2x4::new(
        (px.x - cu) / scale,
        1.0,
        0.0,
        fx * n.x * r2,
        (px.y - cv) / scale,
        0.0,
        1.0,
        fy * n.y * r2,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let base = Camera::default_eyecam();
        let o = Vector4::new(0.004, 1.5, -2.0, 0.003);
        let cam = with_offsets(&base, &o).unwrap();
        let px = Point2::new(520.0, 90.0);
        let n = cam.pixel_to_normalized(px);
        let dn = ray_derivative(&cam, 1.0 + o[0], n).unwrap();
        let q = Vector2::new(0.31, -0.22);
        let qpx = cam.normalized_to_pixel(q);
        let dp = pixel_derivative(&cam, 1.0 + o[0], q, qpx);
        let steps = [1e-6, 1e-4, 1e-4, 1e-6];
        for k in 0..4 {
            let mut a = o;
            let mut b = o;
            a[k] += steps[k];
            b[k] -= steps[k];
            let (ca, cb) = (
                with_offsets(&base, &a).unwrap(),
                with_offsets(&base, &b).unwrap(),
            );
            let fd = (ca.pixel_to_normalized(px) - cb.pixel_to_normalized(px)) / (2.0 * steps[k]);
            let fp = (ca.normalized_to_pixel(q) - cb.normalized_to_pixel(q)) / (2.0 * steps[k]);
            for i in 0..2 {
                assert!(
                    (fd[i] - dn[(i, k)]).abs() < 1e-5 * (1.0 + dn[(i, k)].abs()),
                    "ray {k} {i}"
                );
                assert!(
                    (fp[i] - dp[(i, k)]).abs() < 1e-4 * (1.0 + dp[(i, k)].abs()),
                    "px {k} {i}"
                );
            }
        }
    }
}
