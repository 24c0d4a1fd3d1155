//! The joint least-squares fit: one Levenberg-Marquardt problem for the 6-DOF pose (and,
//! optionally, the camera's focal length, principal point and k1) over the five lights'
//! image positions and the window phases of every strip.
//!
//! Why both: a window's phase measures the angle of the rays through it (attitude and
//! lens), the lights where known target points appear (the pixel-to-target map). Only
//! together do they give the camera centre; and with the lens free, the fringes' phase
//! gradient across the image (f k L / d pixels a period) is what fixes the focal length,
//! so a slightly wrong camera file does not become a wrong height.
//!
//! Parameters are increments: position (m), rotation `R = R0 Exp(w)` (camera frame, rad),
//! then the lens ones. Pose columns of the Jacobian are analytic, lens ones numeric.

use super::demod::WindowPhase;
use super::model::StripModel;
use crate::camera::{Camera, Distortion};
use crate::pose::Pose;
use nalgebra::{DMatrix, DVector, Matrix3, Point2, UnitQuaternion, Vector2, Vector3};
use std::f64::consts::TAU;

/// Which lens parameters the fit may move, and the prior that holds them to the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensFreedom {
    /// Free focal length (fx and fy scaled together) and principal point and k1.
    pub free: bool,
    /// Prior one-sigma: relative focal, principal point (px), k1.
    pub sigma_focal: f64,
    pub sigma_centre_px: f64,
    pub sigma_k1: f64,
}

impl LensFreedom {
    pub const FIXED: LensFreedom = LensFreedom {
        free: false,
        sigma_focal: 0.0,
        sigma_centre_px: 0.0,
        sigma_k1: 0.0,
    };
    fn count(&self) -> usize {
        if self.free {
            4
        } else {
            0
        }
    }
}

/// A light measurement: known target point, measured pixel, one-sigma px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightObs {
    pub target: Vector3<f64>,
    pub pixel: Point2<f64>,
    pub sigma: f64,
}

/// What the fit hands back.
#[derive(Debug, Clone)]
pub struct FitResult {
    pub pose: Pose,
    /// The lens the fit ended with (the file's when the lens was fixed).
    pub camera: Camera,
    /// Sum of squared normalised residuals, and its degrees of freedom.
    pub chi2: f64,
    pub dof: usize,
    /// Pose covariance (position m, rotation increment rad), scaled by the residual.
    pub covariance: nalgebra::Matrix6<f64>,
    /// Normalised residuals: lights (2 per light) then windows, in input order.
    pub residuals: Vec<f64>,
    pub iterations: usize,
    /// Lens offsets from the base camera (relative focal, centre u, v px, k1) and their
    /// covariance (scaled like the pose's), when the lens was free.
    pub lens: Option<([f64; 4], nalgebra::Matrix4<f64>)>,
}

/// The fit's inputs.
pub struct Problem<'a> {
    pub base_camera: &'a Camera,
    pub strips: &'a [StripModel],
    pub lights: &'a [LightObs],
    pub windows: &'a [WindowPhase],
    /// Absolute measured phase of each window (predicted + residual + 2 pi n), rad.
    pub measured: &'a [f64],
    pub lens: LensFreedom,
    /// True when `base_camera` is the camera the windows' rays were computed with, so
    /// those rays can be used as they are (the lens being fixed).
    pub table_rays: bool,
}

#[derive(Clone, Copy)]
struct State {
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    /// relative focal, centre u, centre v (px), k1: offsets from the base camera.
    lens: [f64; 4],
}

impl Problem<'_> {
    fn camera_of(&self, lens: &[f64; 4]) -> Option<Camera> {
        if !self.lens.free {
            return Some(self.base_camera.clone());
        }
        let c = self.base_camera;
        let (fx, fy) = c.focal();
        let (cu, cv) = c.principal_point();
        let d = c.distortion();
        let s = 1.0 + lens[0];
        c.with_intrinsics(
            (fx * s, fy * s),
            (cu + lens[1], cv + lens[2]),
            Distortion {
                k1: d.k1 + lens[3],
                ..d
            },
        )
        .ok()
    }

    /// Residuals at a state; `None` if the state is unphysical (behind the camera...).
    fn residuals(&self, s: &State, with_jacobian: bool) -> Option<(DVector<f64>, DMatrix<f64>)> {
        let np = 6 + self.lens.count();
        let prior = if self.lens.free { 4 } else { 0 };
        let m = 2 * self.lights.len() + self.windows.len() + prior;
        let mut r = DVector::zeros(m);
        let mut j = DMatrix::zeros(if with_jacobian { m } else { 0 }, np);
        let cam = self.camera_of(&s.lens)?;
        let rot = s.rotation.to_rotation_matrix();
        let rt = rot.inverse();
        let mut row = 0;
        for l in self.lights {
            let p = rt * (l.target - s.position);
            if p.z <= 1e-6 {
                return None;
            }
            let px = cam.project(&p)?;
            r[row] = (px.x - l.pixel.x) / l.sigma;
            r[row + 1] = (px.y - l.pixel.y) / l.sigma;
            if with_jacobian {
                let n = Vector2::new(p.x / p.z, p.y / p.z);
                let jp = cam.pixel_jacobian(n)
                    * nalgebra::Matrix2x3::new(
                        1.0 / p.z,
                        0.0,
                        -p.x / (p.z * p.z),
                        0.0,
                        1.0 / p.z,
                        -p.y / (p.z * p.z),
                    );
                let dpos = jp * (-rt.matrix());
                let drot = jp * p.cross_matrix();
                for k in 0..3 {
                    for i in 0..2 {
                        j[(row + i, k)] = dpos[(i, k)] / l.sigma;
                        j[(row + i, 3 + k)] = drot[(i, k)] / l.sigma;
                    }
                }
            }
            row += 2;
        }
        for (w, meas) in self.windows.iter().zip(self.measured) {
            let n = if self.lens.free || !self.table_rays {
                cam.pixel_to_normalized(w.pixel)
            } else {
                w.ray
            };
            let nn = Vector3::new(n.x, n.y, 1.0);
            let ray = rot * nn;
            let strip = &self.strips[w.strip];
            let (phi, grad) = strip.phase_and_gradient(&ray)?;
            r[row] = (phi - meas) / w.sigma;
            if with_jacobian {
                let a = rt * grad;
                let drot = nn.cross(&a);
                for k in 0..3 {
                    j[(row, 3 + k)] = drot[k] / w.sigma;
                }
            }
            row += 1;
        }
        if self.lens.free {
            let f = &self.lens;
            let sig = [
                f.sigma_focal,
                f.sigma_centre_px,
                f.sigma_centre_px,
                f.sigma_k1,
            ];
            for k in 0..4 {
                r[row + k] = s.lens[k] / sig[k];
                if with_jacobian {
                    j[(row + k, 6 + k)] = 1.0 / sig[k];
                }
            }
        }
        if with_jacobian && self.lens.free {
            // Lens columns by central differences (lights and windows only).
            let steps = [1e-6, 1e-3, 1e-3, 1e-6];
            for k in 0..4 {
                let mut a = *s;
                let mut b = *s;
                a.lens[k] += steps[k];
                b.lens[k] -= steps[k];
                let ra = self.residuals(&a, false)?.0;
                let rb = self.residuals(&b, false)?.0;
                for i in 0..m - prior {
                    j[(i, 6 + k)] = (ra[i] - rb[i]) / (2.0 * steps[k]);
                }
            }
        }
        Some((r, j))
    }

    /// Levenberg-Marquardt from `start`.
    pub fn solve(&self, start: &Pose, max_iterations: usize) -> Option<FitResult> {
        let np = 6 + self.lens.count();
        let mut s = State {
            position: start.position,
            rotation: start.rotation,
            lens: [0.0; 4],
        };
        let (mut r, mut j) = self.residuals(&s, true)?;
        let mut cost = r.norm_squared();
        let mut lambda = 1e-4;
        let mut iterations = 0;
        for _ in 0..max_iterations {
            iterations += 1;
            let jt = j.transpose();
            let h = &jt * &j;
            let g = &jt * &r;
            let mut accepted = false;
            let mut small = false;
            for _ in 0..8 {
                let mut a = h.clone();
                for k in 0..np {
                    a[(k, k)] += lambda * (h[(k, k)] + 1e-12);
                }
                let Some(chol) = a.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let step = -chol.solve(&g);
                let trial = apply(&s, &step);
                if let Some((r2, j2)) = self.residuals(&trial, true) {
                    let c2 = r2.norm_squared();
                    if c2 <= cost {
                        small = step.rows(0, 3).norm() < 1e-8 && step.rows(3, 3).norm() < 1e-9;
                        s = trial;
                        r = r2;
                        j = j2;
                        small |= cost - c2 < 1e-9 * cost.max(1e-12);
                        cost = c2;
                        lambda = (lambda * 0.3).max(1e-9);
                        accepted = true;
                        break;
                    }
                }
                lambda *= 10.0;
            }
            if !accepted || small {
                break;
            }
        }
        let dof = r.len().saturating_sub(np).max(1);
        let jt = j.transpose();
        let h = &jt * &j;
        let cov_full = h.try_inverse()?;
        let scale = (cost / dof as f64).max(1.0);
        let mut covariance = nalgebra::Matrix6::zeros();
        for a in 0..6 {
            for b in 0..6 {
                covariance[(a, b)] = cov_full[(a, b)] * scale;
            }
        }
        let lens = self.lens.free.then(|| {
            let mut c = nalgebra::Matrix4::zeros();
            for a in 0..4 {
                for b in 0..4 {
                    c[(a, b)] = cov_full[(6 + a, 6 + b)] * scale;
                }
            }
            (s.lens, c)
        });
        Some(FitResult {
            lens,
            pose: Pose::new(s.position, s.rotation),
            camera: self.camera_of(&s.lens)?,
            chi2: cost,
            dof,
            covariance,
            residuals: r.iter().copied().collect(),
            iterations,
        })
    }
}

fn apply(s: &State, step: &DVector<f64>) -> State {
    let w = Vector3::new(step[3], step[4], step[5]);
    let mut out = *s;
    out.position += Vector3::new(step[0], step[1], step[2]);
    out.rotation = s.rotation * UnitQuaternion::from_scaled_axis(w);
    if step.len() > 6 {
        for k in 0..4 {
            out.lens[k] += step[6 + k];
        }
    }
    out
}

/// One-sigma roll, pitch, yaw from a covariance of the rotation increment.
pub fn attitude_sigma(pose: &Pose, covariance: &nalgebra::Matrix6<f64>) -> [f64; 3] {
    let base = pose.rpy();
    let base = [base.0, base.1, base.2];
    let mut jac = Matrix3::zeros();
    let h = 1e-7;
    for k in 0..3 {
        let mut w = Vector3::zeros();
        w[k] = h;
        let p = Pose::new(
            pose.position,
            pose.rotation * UnitQuaternion::from_scaled_axis(w),
        );
        let a = p.rpy();
        let a = [a.0, a.1, a.2];
        for i in 0..3 {
            jac[(i, k)] = wrap(a[i] - base[i]) / h;
        }
    }
    let c = covariance.fixed_view::<3, 3>(3, 3);
    let cr = jac * c * jac.transpose();
    [cr[(0, 0)].sqrt(), cr[(1, 1)].sqrt(), cr[(2, 2)].sqrt()]
}

/// Wraps an angle to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    a - TAU * ((a + std::f64::consts::PI) / TAU).floor()
}
