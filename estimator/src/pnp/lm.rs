//! A small Levenberg-Marquardt solver for dense problems of a few parameters (pose fits).
//!
//! Why our own: the fits here have 6 to ~12 parameters and 10 to a few hundred residuals,
//! run every frame, and need manifold updates (rotations). The problem supplies residuals
//! and their Jacobian at a point and how to apply a step (`retract`); the solver adapts
//! the damping (Nielsen's rule) and stops on a small step, a small gradient or the
//! iteration limit. The normal matrix J^T J at the solution is returned so callers can
//! derive covariances.
//!
//! Example (fitting y = a exp(b x)):
//! ```
//! use estimator::pnp::lm::{LeastSquares, LmOptions, solve};
//! use nalgebra::{DMatrix, DVector};
//! struct Exp { xs: Vec<f64>, ys: Vec<f64> }
//! impl LeastSquares for Exp {
//!     type Params = DVector<f64>;
//!     fn dims(&self) -> (usize, usize) { (self.xs.len(), 2) }
//!     fn evaluate(&self, p: &DVector<f64>, r: &mut DVector<f64>, j: &mut DMatrix<f64>) -> bool {
//!         for (i, (&x, &y)) in self.xs.iter().zip(&self.ys).enumerate() {
//!             let e = (p[1] * x).exp();
//!             r[i] = p[0] * e - y;
//!             j[(i, 0)] = e;
//!             j[(i, 1)] = p[0] * x * e;
//!         }
//!         true
//!     }
//!     fn retract(&self, p: &DVector<f64>, step: &DVector<f64>) -> DVector<f64> { p + step }
//! }
//! let xs: Vec<f64> = (0..10).map(|i| i as f64 * 0.1).collect();
//! let ys = xs.iter().map(|x| 2.0 * (0.5 * x).exp()).collect();
//! let fit = solve(&Exp { xs, ys }, DVector::from_vec(vec![1.0, 0.0]), &LmOptions::default());
//! assert!((fit.params[0] - 2.0).abs() < 1e-6 && (fit.params[1] - 0.5).abs() < 1e-6);
//! ```

use nalgebra::{DMatrix, DVector};

/// A nonlinear least-squares problem: minimise 1/2 |r(p)|^2.
pub trait LeastSquares {
    type Params: Clone;
    /// (number of residuals, number of step parameters).
    fn dims(&self) -> (usize, usize);
    /// Fills residuals and the Jacobian d r / d step at `p`; false when `p` is invalid
    /// (e.g. a point behind the camera), which the solver treats as a rejected step.
    fn evaluate(&self, p: &Self::Params, r: &mut DVector<f64>, j: &mut DMatrix<f64>) -> bool;
    /// Applies a step (the parameters may live on a manifold).
    fn retract(&self, p: &Self::Params, step: &DVector<f64>) -> Self::Params;
}

/// Stopping rules.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    pub max_iterations: usize,
    /// Stop when the step is below this times (|p| scale ~ 1).
    pub step_tolerance: f64,
    /// Stop when the largest gradient component is below this.
    pub gradient_tolerance: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 50,
            step_tolerance: 1e-10,
            gradient_tolerance: 1e-10,
        }
    }
}

/// The result of a fit.
#[derive(Debug, Clone)]
pub struct LmFit<P> {
    pub params: P,
    /// Residuals at the solution.
    pub residuals: DVector<f64>,
    /// J^T J at the solution (its inverse times sigma^2 is the covariance of the step).
    pub normal: DMatrix<f64>,
    pub iterations: usize,
    /// True when a tolerance stopped the solver (not the iteration limit or a failure).
    pub converged: bool,
    /// False when even the starting point could not be evaluated.
    pub valid: bool,
}

impl<P> LmFit<P> {
    /// Sum of squared residuals.
    pub fn sum_squares(&self) -> f64 {
        self.residuals.norm_squared()
    }
    /// Root-mean-square residual.
    pub fn rms(&self) -> f64 {
        (self.sum_squares() / self.residuals.len().max(1) as f64).sqrt()
    }
}

/// Runs Levenberg-Marquardt from `start`.
pub fn solve<L: LeastSquares>(problem: &L, start: L::Params, opt: &LmOptions) -> LmFit<L::Params> {
    let (m, n) = problem.dims();
    let mut r = DVector::zeros(m);
    let mut j = DMatrix::zeros(m, n);
    let mut p = start;
    if !problem.evaluate(&p, &mut r, &mut j) || r.iter().any(|v| !v.is_finite()) {
        return LmFit {
            params: p,
            residuals: r,
            normal: DMatrix::zeros(n, n),
            iterations: 0,
            converged: false,
            valid: false,
        };
    }
    let mut cost = r.norm_squared();
    let mut jtj = j.tr_mul(&j);
    let mut g = j.tr_mul(&r);
    let mut mu = 1e-3 * (0..n).map(|i| jtj[(i, i)]).fold(0.0, f64::max).max(1e-12);
    let mut nu = 2.0;
    let mut r_new = DVector::zeros(m);
    let mut j_new = DMatrix::zeros(m, n);
    let mut converged = false;
    let mut it = 0;
    while it < opt.max_iterations {
        it += 1;
        if g.amax() < opt.gradient_tolerance {
            converged = true;
            break;
        }
        let mut a = jtj.clone();
        for i in 0..n {
            a[(i, i)] += mu;
        }
        let Some(step) = a.cholesky().map(|c| c.solve(&(-&g))) else {
            mu *= nu;
            nu *= 2.0;
            continue;
        };
        if step.norm() < opt.step_tolerance {
            converged = true;
            break;
        }
        let candidate = problem.retract(&p, &step);
        let ok = problem.evaluate(&candidate, &mut r_new, &mut j_new)
            && r_new.iter().all(|v| v.is_finite());
        let new_cost = if ok {
            r_new.norm_squared()
        } else {
            f64::INFINITY
        };
        // Gain ratio: actual against predicted decrease of the cost.
        let predicted = step.dot(&(mu * &step - &g));
        let rho = (cost - new_cost) / predicted.max(1e-300);
        if ok && new_cost < cost {
            p = candidate;
            std::mem::swap(&mut r, &mut r_new);
            std::mem::swap(&mut j, &mut j_new);
            let decrease = cost - new_cost;
            cost = new_cost;
            jtj = j.tr_mul(&j);
            g = j.tr_mul(&r);
            mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            nu = 2.0;
            if decrease <= 1e-15 * cost.max(1e-300) {
                converged = true;
                break;
            }
        } else {
            mu *= nu;
            nu *= 2.0;
            if !mu.is_finite() {
                break;
            }
        }
    }
    LmFit {
        params: p,
        residuals: r,
        normal: jtj,
        iterations: it,
        converged,
        valid: true,
    }
}
