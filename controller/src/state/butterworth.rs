//! The thesis's baseline (Tournier 2006, section 4): velocity as the finite difference
//! of successive poses through a 2nd-order Butterworth low-pass. No model, no latency
//! compensation: the position is the newest pose as it was captured and the velocity
//! carries the filter's group delay on top of the pose latency. Kept so flights can be
//! compared against what the thesis flew.

use super::{seconds_between, Estimate, FuseResult, PositionFix, VelocityEstimator};
use crate::interface::Fusion;
use nalgebra::Vector3;

/// A gap longer than this between poses restarts the difference (a velocity across
/// a long gap is meaningless), s.
const MAX_GAP_S: f64 = 1.0;

/// Biquad coefficients of a 2nd-order Butterworth low-pass (bilinear transform with
/// pre-warping): y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    pub a: [f64; 2],
}

impl Biquad {
    /// `cutoff_hz` must lie below half of `rate_hz` (checked by the config).
    pub fn butterworth_lowpass(cutoff_hz: f64, rate_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - sqrt2 * k + k * k) * norm],
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Taps {
    x: [Vector3<f64>; 2],
    y: [Vector3<f64>; 2],
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct ButterworthVelocity {
    coeffs: Biquad,
    taps: Taps,
    primed: bool,
    last: Option<(u64, Vector3<f64>)>,
    velocity: Vector3<f64>,
}

impl ButterworthVelocity {
    pub fn new(cutoff_hz: f64, rate_hz: f64) -> Self {
        Self {
            coeffs: Biquad::butterworth_lowpass(cutoff_hz, rate_hz),
            taps: Taps::default(),
            primed: false,
            last: None,
            velocity: Vector3::zeros(),
        }
    }

    fn filter(&mut self, x: Vector3<f64>) -> Vector3<f64> {
        if !self.primed {
            // Start at steady state on the first difference instead of ringing up
            // from zero.
            self.taps = Taps {
                x: [x; 2],
                y: [x; 2],
            };
            self.primed = true;
        }
        let Biquad { b, a } = self.coeffs;
        let t = &mut self.taps;
        let y = b[0] * x + b[1] * t.x[0] + b[2] * t.x[1] - a[0] * t.y[0] - a[1] * t.y[1];
        t.x = [x, t.x[0]];
        t.y = [y, t.y[0]];
        y
    }
}

impl VelocityEstimator for ButterworthVelocity {
    fn record_acceleration(&mut self, _t_ns: u64, _accel: Vector3<f64>) {}

    fn fuse(&mut self, fix: &PositionFix) -> FuseResult {
        if !fix.is_sane() {
            return FuseResult {
                fusion: Fusion::Malformed,
                innovation: None,
            };
        }
        let Some((t_last, p_last)) = self.last else {
            self.last = Some((fix.capture_ns, fix.position));
            return FuseResult {
                fusion: Fusion::Initialised,
                innovation: None,
            };
        };
        if fix.capture_ns <= t_last {
            return FuseResult {
                fusion: Fusion::Stale,
                innovation: None,
            };
        }
        let dt = seconds_between(t_last, fix.capture_ns);
        self.last = Some((fix.capture_ns, fix.position));
        if dt > MAX_GAP_S {
            self.primed = false;
            self.velocity = Vector3::zeros();
            return FuseResult {
                fusion: Fusion::Initialised,
                innovation: None,
            };
        }
        self.velocity = self.filter((fix.position - p_last) / dt);
        // No model, hence no gate: the baseline takes every pose.
        FuseResult {
            fusion: Fusion::Accepted { mahalanobis2: 0.0 },
            innovation: Some(fix.position - p_last),
        }
    }

    fn estimate(&mut self, _now_ns: u64) -> Option<Estimate> {
        self.last.map(|(_, p)| Estimate {
            position: p,
            velocity: self.velocity,
            disturbance: Vector3::zeros(),
        })
    }

    fn newest_capture_ns(&self) -> Option<u64> {
        self.last.map(|l| l.0)
    }

    fn reset(&mut self) {
        *self = Self {
            coeffs: self.coeffs,
            taps: Taps::default(),
            primed: false,
            last: None,
            velocity: Vector3::zeros(),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Independent truth: the analogue Butterworth magnitude |H(j w)| = 1/sqrt(1 +
    /// (w/wc)^4) at the (pre-warped) cutoff is 1/sqrt(2), and the DC gain is 1.
    #[test]
    fn biquad_has_unit_dc_gain_and_minus_3db_at_cutoff() {
        let (fc, fs) = (3.0, 20.0);
        let q = Biquad::butterworth_lowpass(fc, fs);
        let gain = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f / fs;
            let z1 = nalgebra::Complex::new(w.cos(), -w.sin());
            let z2 = z1 * z1;
            let num = q.b[0] + q.b[1] * z1 + q.b[2] * z2;
            let den = 1.0 + q.a[0] * z1 + q.a[1] * z2;
            (num / den).norm()
        };
        assert!((gain(0.0) - 1.0).abs() < 1e-12);
        assert!((gain(fc) - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9);
        assert!(gain(9.0) < 0.1);
    }
}
