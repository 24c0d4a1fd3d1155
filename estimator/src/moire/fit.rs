//! The joint least-squares fit: one Levenberg-Marquardt problem for the 6-DOF pose (and,
//! optionally, the camera's focal length, principal point and k1 under a prior) over
//! the five lights' image positions and the window phases of every strip.
//!
//! Why both: a window's phase measures the angle of the rays through it (attitude and
//! lens), the lights where known target points appear (the pixel-to-target map). Only
//! together do they give the camera centre; and with the lens free, the fringes' phase
//! gradient across the image (f k L / d pixels a period) is what fixes the focal length,
//! so a slightly wrong camera file does not become a wrong height.
//!
//! With the lens held, [`Problem::lens_evidence`] still says what the frame knows about
//! the lens: the Schur complement of the pose in the normal equations (the lens
//! information with the pose marginalised out), the gradient there, and how the pose
//! would move with the lens. That is what tests the camera file against each frame and
//! what the solver accumulates to learn the lens.
//!
//! A strip's windows share the error the rulings' folded terms leave ([`super::demod`]):
//! their rows are decorrelated with that covariance before they enter the normal
//! equations, so a term that can only shift a strip's phase as a whole costs the fit
//! that one combination, not every window's weight.
//!
//! Parameters are increments: position (m), rotation `R = R0 Exp(w)` (camera frame,
//! rad), then the lens offsets ([`super::lens`]). All Jacobian columns are analytic.

use super::demod::{WindowPhase, NC};
use super::lens::{pixel_derivative, ray_derivative, with_offsets, LensPrior};
use super::model::StripModel;
use crate::camera::Camera;
use crate::motion::RowMotion;
use crate::pose::Pose;
use nalgebra::{
    DMatrix, DVector, Matrix3, Matrix4, Matrix6, Matrix6x4, Point2, UnitQuaternion, Vector2,
    Vector3, Vector4, Vector6,
};
use std::f64::consts::TAU;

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
    /// The lens the fit ended with (the base camera when the lens was held).
    pub camera: Camera,
    /// Sum of squared normalised residuals (prior rows included), and its dof.
    pub chi2: f64,
    pub dof: usize,
    /// Pose covariance (position m, rotation increment rad), scaled by the residual;
    /// with the lens free, marginal over the lens.
    pub covariance: Matrix6<f64>,
    /// Pose covariance were the lens known exactly (what the frame's own noise allows).
    pub conditional: Matrix6<f64>,
    /// Normalised residuals: lights (2 per light) then windows, in input order.
    pub residuals: Vec<f64>,
    pub iterations: usize,
    /// Lens offsets from the base camera and their covariance, when the lens was free.
    pub lens: Option<(Vector4<f64>, Matrix4<f64>)>,
    /// The rolling shutter's rate as this frame measured it (the given rate plus the
    /// fitted correction), when the frame has one.
    pub rate: Option<crate::motion::Rate>,
}

/// What one frame says about the lens at a pose, the lens held at the base camera.
#[derive(Debug, Clone, Copy)]
pub struct LensEvidence {
    /// Lens information with the pose marginalised out (unscaled).
    pub information: Matrix4<f64>,
    /// Gradient of half the chi-square with respect to the lens offsets (pose out).
    pub gradient: Vector4<f64>,
    /// d(pose increment) / d(lens offsets): how the fitted pose follows the lens.
    pub sensitivity: Matrix6x4<f64>,
    pub chi2: f64,
    pub dof: usize,
}

/// The fit's inputs.
pub struct Problem<'a> {
    pub base_camera: &'a Camera,
    pub strips: &'a [StripModel],
    pub lights: &'a [LightObs],
    pub windows: &'a [WindowPhase],
    /// Absolute measured phase of each window (predicted + residual + 2 pi n), rad.
    pub measured: &'a [f64],
    /// `None`: the lens is held at the base camera; otherwise free under this prior.
    pub lens: Option<LensPrior>,
    /// True when `base_camera` is the camera the windows' rays were computed with, so
    /// those rays can be used as they are while the lens is held.
    pub table_rays: bool,
    /// A rolling shutter's motion, when the frame has one: the lights and windows were
    /// moved to the middle row's time with its rate, and the fit also solves for a
    /// correction to that rate (under the rate's prior), each observation at its own
    /// row's time ([`crate::motion`]).
    pub rolling: Option<RowMotion>,
}

/// Per leaky strip: its window indices and the Cholesky factor of their correlated
/// covariance (see [`Problem::whitening`]).
struct Whitening(Vec<(Vec<usize>, DMatrix<f64>)>);

impl Whitening {
    /// Multiplies each strip's window rows (from row `first` on) of the residuals and
    /// of the Jacobian, when it has rows, by `L^-1`.
    fn apply(&self, r: &mut DVector<f64>, j: &mut DMatrix<f64>, first: usize) -> Option<()> {
        for (idx, l) in &self.0 {
            let n = idx.len();
            let rs = DVector::from_fn(n, |a, _| r[first + idx[a]]);
            let rs = l.solve_lower_triangular(&rs)?;
            for (a, &k) in idx.iter().enumerate() {
                r[first + k] = rs[a];
            }
            if j.nrows() > 0 {
                let js = DMatrix::from_fn(n, j.ncols(), |a, c| j[(first + idx[a], c)]);
                let js = l.solve_lower_triangular(&js)?;
                for (a, &k) in idx.iter().enumerate() {
                    for c in 0..j.ncols() {
                        j[(first + k, c)] = js[(a, c)];
                    }
                }
            }
        }
        Some(())
    }
}

#[derive(Clone, Copy)]
struct State {
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    lens: Vector4<f64>,
    /// Correction to a rolling shutter's rate: velocity (m/s), angular rate (rad/s).
    rate: Vector6<f64>,
}

impl Problem<'_> {
    /// Residuals at a state, with the Jacobian when `cols` is 6 (pose) or 10 (pose and
    /// lens); prior rows when `prior`. `None` if the state is unphysical.
    fn evaluate(
        &self,
        s: &State,
        cols: usize,
        prior: bool,
        whiten: &Whitening,
    ) -> Option<(DVector<f64>, DMatrix<f64>)> {
        let lens_cols = cols == 10 || cols == 16;
        let rolling = self.rolling.filter(|_| cols == 12 || cols == 16);
        let rate_col = if lens_cols { 10 } else { 6 };
        let extra = if prior { 4 } else { 0 } + if rolling.is_some() { 6 } else { 0 };
        let m = 2 * self.lights.len() + self.windows.len() + extra;
        let mut r = DVector::zeros(m);
        let mut j = DMatrix::zeros(if cols > 0 { m } else { 0 }, cols);
        let cam = with_offsets(self.base_camera, &s.lens)?;
        let scale = 1.0 + s.lens[0];
        let rot = s.rotation.to_rotation_matrix();
        // A row's pose: the fitted one moved by the rate correction over the row's time.
        let at_row = |y: f64| match &rolling {
            Some(m) => {
                let tau = m.row_offset_s(y);
                let w = Vector3::new(s.rate[3], s.rate[4], s.rate[5]) * tau;
                let r = (s.rotation * UnitQuaternion::from_scaled_axis(w)).to_rotation_matrix();
                let v = Vector3::new(s.rate[0], s.rate[1], s.rate[2]);
                (tau, r, s.position + v * tau)
            }
            None => (0.0, rot, s.position),
        };
        let mut row = 0;
        for l in self.lights {
            let (tau, rot, position) = at_row(l.pixel.y);
            let rt = rot.inverse();
            let p = rt * (l.target - position);
            if p.z <= 1e-6 {
                return None;
            }
            let n = Vector2::new(p.x / p.z, p.y / p.z);
            let px = cam.normalized_to_pixel(n);
            r[row] = (px.x - l.pixel.x) / l.sigma;
            r[row + 1] = (px.y - l.pixel.y) / l.sigma;
            if cols > 0 {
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
                for i in 0..2 {
                    for k in 0..3 {
                        j[(row + i, k)] = dpos[(i, k)] / l.sigma;
                        j[(row + i, 3 + k)] = drot[(i, k)] / l.sigma;
                        if rolling.is_some() {
                            j[(row + i, rate_col + k)] = tau * dpos[(i, k)] / l.sigma;
                            j[(row + i, rate_col + 3 + k)] = tau * drot[(i, k)] / l.sigma;
                        }
                    }
                }
                if lens_cols {
                    let dl = pixel_derivative(&cam, scale, n, px);
                    for i in 0..2 {
                        for k in 0..4 {
                            j[(row + i, 6 + k)] = dl[(i, k)] / l.sigma;
                        }
                    }
                }
            }
            row += 2;
        }
        let moved = s.lens != Vector4::zeros() || !self.table_rays;
        for (w, meas) in self.windows.iter().zip(self.measured) {
            let n = if moved {
                cam.pixel_to_normalized(w.pixel)
            } else {
                w.ray
            };
            let nn = Vector3::new(n.x, n.y, 1.0);
            let (tau, rot, _) = at_row(w.pixel.y);
            let (phi, grad) = self.strips[w.strip].phase_and_gradient(&(rot * nn))?;
            r[row] = (phi - meas) / w.noise;
            if cols > 0 {
                let a = rot.inverse() * grad;
                let drot = nn.cross(&a);
                for k in 0..3 {
                    j[(row, 3 + k)] = drot[k] / w.noise;
                    if rolling.is_some() {
                        j[(row, rate_col + 3 + k)] = tau * drot[k] / w.noise;
                    }
                }
                if lens_cols {
                    let dn = ray_derivative(&cam, scale, n)?;
                    let dl = Vector2::new(a.x, a.y).transpose() * dn;
                    for k in 0..4 {
                        j[(row, 6 + k)] = dl[k] / w.noise;
                    }
                }
            }
            row += 1;
        }
        whiten.apply(&mut r, &mut j, 2 * self.lights.len())?;
        if let Some(m) = &rolling {
            // The rate correction under the given rate's prior, after the lens prior.
            let at = row + if prior { 4 } else { 0 };
            for k in 0..6 {
                let sigma = if k < 3 {
                    m.sigma_velocity
                } else {
                    m.sigma_omega
                };
                r[at + k] = s.rate[k] / sigma;
                j[(at + k, rate_col + k)] = 1.0 / sigma;
            }
        }
        if let (true, Some(p)) = (prior, &self.lens) {
            // r = U (x - mean) with U^T U the information: |r|^2 is the prior's chi-square.
            let u = p.information.cholesky()?.l().transpose();
            let rp = u * (s.lens - p.mean);
            for k in 0..4 {
                r[row + k] = rp[k];
                if lens_cols {
                    for c in 0..4 {
                        j[(row + k, 6 + c)] = u[(k, c)];
                    }
                }
            }
        }
        Some((r, j))
    }

    /// The decorrelation of each strip's window rows: with the leak patterns `G` (rows
    /// `leak_vec / noise`) a strip's normalised rows have covariance `I + G G^T`, and
    /// `L^-1` (`L L^T` that covariance) makes them independent with unit variance, so
    /// the sum of squares is the exact chi-square. It depends on the windows alone:
    /// built once a fit, applied at every evaluation. `None` if a covariance is not
    /// positive definite (it always is: `I` plus a Gram matrix).
    fn whitening(&self) -> Option<Whitening> {
        let mut strips = Vec::new();
        for s in 0..self.strips.len() {
            let idx: Vec<usize> = (0..self.windows.len())
                .filter(|&k| self.windows[k].strip == s)
                .collect();
            let leaky = idx
                .iter()
                .any(|&k| self.windows[k].leak_vec.iter().any(|v| *v != 0.0));
            if !leaky {
                continue;
            }
            let n = idx.len();
            let g = DMatrix::from_fn(n, NC, |a, c| {
                let w = &self.windows[idx[a]];
                w.leak_vec[c] / w.noise
            });
            let l = (DMatrix::identity(n, n) + &g * g.transpose())
                .cholesky()?
                .l();
            strips.push((idx, l));
        }
        Some(Whitening(strips))
    }

    fn cols(&self) -> usize {
        let pose_lens = if self.lens.is_some() { 10 } else { 6 };
        pose_lens + if self.rolling.is_some() { 6 } else { 0 }
    }

    /// Levenberg-Marquardt from `start` (the lens from the prior's mean).
    pub fn solve(&self, start: &Pose, max_iterations: usize) -> Option<FitResult> {
        let np = self.cols();
        let prior = self.lens.is_some();
        let mut s = State {
            position: start.position,
            rotation: start.rotation,
            lens: self.lens.map(|p| p.mean).unwrap_or_else(Vector4::zeros),
            rate: Vector6::zeros(),
        };
        let whiten = self.whitening()?;
        let layout = (self.lens.is_some(), self.rolling.is_some());
        let (mut r, mut j) = self.evaluate(&s, np, prior, &whiten)?;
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
                let trial = apply(&s, &step, layout);
                if let Some((r2, j2)) = self.evaluate(&trial, np, prior, &whiten) {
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
        let h = j.transpose() * &j;
        let cov_full = h.clone().try_inverse()?;
        let scale = (cost / dof as f64).max(1.0);
        let covariance: Matrix6<f64> = cov_full.fixed_view::<6, 6>(0, 0) * scale;
        // Were the lens known exactly: the lens's rows and columns left out, the
        // rate's (unknown either way) kept and marginalised.
        let keep: Vec<usize> = (0..np)
            .filter(|&k| !(prior && (6..10).contains(&k)))
            .collect();
        let hk = DMatrix::from_fn(keep.len(), keep.len(), |a, b| h[(keep[a], keep[b])]);
        let conditional = hk.try_inverse()?.fixed_view::<6, 6>(0, 0).into_owned() * scale;
        let lens = prior.then(|| (s.lens, cov_full.fixed_view::<4, 4>(6, 6) * scale));
        let data_rows =
            r.len() - if prior { 4 } else { 0 } - if self.rolling.is_some() { 6 } else { 0 };
        let rate = self.rolling.map(|m| crate::motion::Rate {
            velocity: m.rate.velocity + Vector3::new(s.rate[0], s.rate[1], s.rate[2]),
            omega: m.rate.omega + Vector3::new(s.rate[3], s.rate[4], s.rate[5]),
        });
        Some(FitResult {
            lens,
            pose: Pose::new(s.position, s.rotation),
            camera: with_offsets(self.base_camera, &s.lens)?,
            chi2: cost,
            dof,
            covariance,
            conditional,
            residuals: r.iter().take(data_rows).copied().collect(),
            iterations,
            rate,
        })
    }

    /// The lens evidence of this frame at `pose`, the lens held at the base camera.
    pub fn lens_evidence(&self, pose: &Pose) -> Option<LensEvidence> {
        let s = State {
            position: pose.position,
            rotation: pose.rotation,
            lens: Vector4::zeros(),
            rate: Vector6::zeros(),
        };
        let (r, j) = self.evaluate(&s, 10, false, &self.whitening()?)?;
        let h = j.transpose() * &j;
        let g = j.transpose() * &r;
        let hpp: Matrix6<f64> = h.fixed_view::<6, 6>(0, 0).into_owned();
        let hpl: Matrix6x4<f64> = h.fixed_view::<6, 4>(0, 6).into_owned();
        let hll: Matrix4<f64> = h.fixed_view::<4, 4>(6, 6).into_owned();
        let gp: nalgebra::Vector6<f64> = g.fixed_rows::<6>(0).into_owned();
        let gl: Vector4<f64> = g.fixed_rows::<4>(6).into_owned();
        let chol = hpp.cholesky()?;
        let x = chol.solve(&hpl);
        Some(LensEvidence {
            information: hll - hpl.transpose() * x,
            gradient: gl - x.transpose() * gp,
            sensitivity: -x,
            chi2: r.norm_squared(),
            dof: r.len().saturating_sub(6).max(1),
        })
    }
}

/// The state moved by a step whose columns are the pose's, then the lens's (when
/// `lens`), then the rate correction's (when `rate`).
fn apply(s: &State, step: &DVector<f64>, (lens, rate): (bool, bool)) -> State {
    let w = Vector3::new(step[3], step[4], step[5]);
    let mut out = *s;
    out.position += Vector3::new(step[0], step[1], step[2]);
    out.rotation = s.rotation * UnitQuaternion::from_scaled_axis(w);
    if lens {
        for k in 0..4 {
            out.lens[k] += step[6 + k];
        }
    }
    if rate {
        let first = if lens { 10 } else { 6 };
        for k in 0..6 {
            out.rate[k] += step[first + k];
        }
    }
    out
}

/// One-sigma roll, pitch, yaw from a covariance of the rotation increment.
pub fn attitude_sigma(pose: &Pose, covariance: &Matrix6<f64>) -> [f64; 3] {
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

#[cfg(test)]
#[path = "fit_tests.rs"]
mod tests;
