//! State estimation: where the vehicle is relative to the target and how fast it moves,
//! from delayed 20 Hz poses. Two estimators behind one trait so flights (and the
//! report) can compare the latency-compensated filter with the thesis's baseline.

mod butterworth;
mod history;
mod kalman;

pub use butterworth::ButterworthVelocity;
pub use history::{CommandHistory, VelocityStep};
pub use kalman::{KalmanParams, LatencyKalman};

use crate::interface::Fusion;
use nalgebra::Vector3;

/// A position of the vehicle's CoG in T, as captured (already moved from the camera
/// to the CoG with the measured attitude), with its per-axis one-sigma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFix {
    pub capture_ns: u64,
    pub position: Vector3<f64>,
    pub sigma: Vector3<f64>,
}

impl PositionFix {
    /// Finite, within 1 km, sigma finite and positive: anything else is refused
    /// before it can touch a filter.
    pub fn is_sane(&self) -> bool {
        self.position.iter().all(|v| v.is_finite() && v.abs() < 1e3)
            && self
                .sigma
                .iter()
                .all(|s| s.is_finite() && *s > 0.0 && *s < 1e3)
    }
}

/// The estimate at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// CoG position in T, metres.
    pub position: Vector3<f64>,
    /// Velocity relative to T, m/s.
    pub velocity: Vector3<f64>,
    /// Unmodelled acceleration (wind, carrier residual), m/s^2; zero if not estimated.
    pub disturbance: Vector3<f64>,
}

/// Outcome of offering a fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuseResult {
    pub fusion: Fusion,
    /// Measured minus predicted position at the capture time, when one was formed.
    pub innovation: Option<Vector3<f64>>,
}

/// A velocity (and position) estimator of the vehicle relative to T.
pub trait VelocityEstimator: Send {
    /// The acceleration relative to T the vehicle was commanded to have from `t_ns`
    /// on (thrust and gravity, minus the carrier's feed-forward acceleration).
    fn record_acceleration(&mut self, t_ns: u64, accel: Vector3<f64>);
    /// T's velocity stepped by `step.dv` at `step.t_ns` (a carrier reversal): the
    /// velocity relative to T steps by `-dv`. Estimators without a model of it ignore it.
    fn record_velocity_step(&mut self, _step: VelocityStep) {}
    /// The state at the newest fix (or the oldest time still kept), not propagated
    /// through the commands since: what the poses themselves say, for decisions that
    /// must not trust the commands (a vehicle resting on the ground does not follow
    /// them). Estimators without such a state give None.
    fn anchored(&self) -> Option<Estimate> {
        None
    }
    /// Offers one position fix, captured at `fix.capture_ns`.
    fn fuse(&mut self, fix: &PositionFix) -> FuseResult;
    /// The estimate at `now_ns` (None before the first fix).
    fn estimate(&mut self, now_ns: u64) -> Option<Estimate>;
    /// Capture stamp of the newest fix used.
    fn newest_capture_ns(&self) -> Option<u64>;
    /// Forget everything (a new flight).
    fn reset(&mut self);
}

/// Nanoseconds to seconds for a forward interval (0 if `to` < `from`).
pub(crate) fn seconds_between(from: u64, to: u64) -> f64 {
    to.saturating_sub(from) as f64 * 1e-9
}
