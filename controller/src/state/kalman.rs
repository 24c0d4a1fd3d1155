//! The latency-compensated Kalman filter. Per axis (T's axes are decoupled for a
//! translating vehicle once the commanded acceleration is known) the state is
//! position, velocity and a disturbance acceleration d:
//!   p' = v,  v' = u + d,  d' = white noise,
//! with u the commanded acceleration from the history. Each pose is fused at its
//! capture time (the filter's anchor moves there), and the estimate at `now` is the
//! anchor propagated through the commands issued since: a 100 ms old pose therefore
//! costs no lag. The disturbance state absorbs wind, drag and the carrier's unmodelled
//! acceleration, so it doubles as the position loop's integral action.

use super::{
    seconds_between, CommandHistory, Estimate, FuseResult, PositionFix, VelocityEstimator,
    VelocityStep,
};
use crate::interface::Fusion;
use nalgebra::{Matrix3, Vector3};

/// Tuning of the filter (see `EstimatorConfig` for the meaning of each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanParams {
    pub accel_noise: f64,
    /// Disturbance random-walk density per axis (x, y, z).
    pub disturbance_noise: [f64; 3],
    pub gate_chi2: f64,
    pub gate_restart_after: u32,
    /// Gated fixes count towards a restart only while each lies within this of the
    /// previous gated one (metres): scattered faults never restart the filter.
    pub restart_consistency_m: f64,
    pub history_s: f64,
    pub max_future_s: f64,
    /// One-sigma of the velocity and disturbance at (re)start.
    pub initial_velocity_sigma: f64,
    pub initial_disturbance_sigma: f64,
}

/// Longest single propagation step, s: longer gaps are split so the covariance grows
/// through finite numbers.
const MAX_STEP_S: f64 = 0.1;
/// Longest dead reckoning, s: a filter without a pose for longer forgets its state
/// (bounding the work of one propagation, whatever the clock does).
const MAX_DEAD_RECKONING_S: f64 = 30.0;
/// Covariance diagonal ceiling: a filter left blind for hours stays finite.
const MAX_VARIANCE: f64 = 1e8;

/// [p, v, d] and covariance, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Kinematic {
    x: [Vector3<f64>; 3],
    p: [Matrix3<f64>; 3],
}

impl Kinematic {
    fn start(fix: &PositionFix, params: &KalmanParams) -> Self {
        let mut x = [Vector3::zeros(); 3];
        let mut p = [Matrix3::zeros(); 3];
        for i in 0..3 {
            x[i] = Vector3::new(fix.position[i], 0.0, 0.0);
            p[i] = Matrix3::from_diagonal(&Vector3::new(
                fix.sigma[i].powi(2),
                params.initial_velocity_sigma.powi(2),
                params.initial_disturbance_sigma.powi(2),
            ));
        }
        Self { x, p }
    }

    /// Exact discretisation of the triple integrator over `dt` with input `u`.
    fn propagate(&mut self, dt: f64, u: Vector3<f64>, params: Option<&KalmanParams>) {
        let mut left = dt;
        while left > 0.0 {
            let h = left.min(MAX_STEP_S);
            left -= h;
            let f = Matrix3::new(1.0, h, 0.5 * h * h, 0.0, 1.0, h, 0.0, 0.0, 1.0);
            for i in 0..3 {
                let x = self.x[i];
                let acc = u[i] + x[2];
                self.x[i] = Vector3::new(x[0] + x[1] * h + 0.5 * acc * h * h, x[1] + acc * h, x[2]);
                if let Some(k) = params {
                    let (h2, h3) = (h * h, h * h * h);
                    let (h4, h5) = (h3 * h, h3 * h2);
                    let qa = k.accel_noise;
                    let qd = k.disturbance_noise[i];
                    let q = Matrix3::new(
                        qa * h3 / 3.0 + qd * h5 / 20.0,
                        qa * h2 / 2.0 + qd * h4 / 8.0,
                        qd * h3 / 6.0,
                        qa * h2 / 2.0 + qd * h4 / 8.0,
                        qa * h + qd * h3 / 3.0,
                        qd * h2 / 2.0,
                        qd * h3 / 6.0,
                        qd * h2 / 2.0,
                        qd * h,
                    );
                    let mut p = f * self.p[i] * f.transpose() + q;
                    for j in 0..3 {
                        p[(j, j)] = p[(j, j)].min(MAX_VARIANCE);
                    }
                    self.p[i] = 0.5 * (p + p.transpose());
                }
            }
        }
    }

    /// T's velocity stepped by `dv`: the relative velocity by `-dv`; the step's time
    /// is uncertain by `time_variance_s2`, which makes the position uncertain by
    /// |dv|^2 times that (the velocity after the step is known exactly).
    fn apply_step(&mut self, step: &VelocityStep, params: Option<&KalmanParams>) {
        for i in 0..3 {
            self.x[i][1] -= step.dv[i];
            if params.is_some() {
                self.p[i][(0, 0)] = (self.p[i][(0, 0)]
                    + step.dv[i].powi(2) * step.time_variance_s2)
                    .min(MAX_VARIANCE);
            }
        }
    }

    fn propagate_through(
        &mut self,
        history: &CommandHistory,
        from: u64,
        to: u64,
        params: Option<&KalmanParams>,
    ) {
        let mut t = from;
        for step in history.steps_in(from, to) {
            history.for_each_piece(t, step.t_ns, |dt, u| self.propagate(dt, u, params));
            self.apply_step(&step, params);
            t = step.t_ns;
        }
        history.for_each_piece(t, to, |dt, u| self.propagate(dt, u, params));
    }
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct LatencyKalman {
    params: KalmanParams,
    history: CommandHistory,
    /// Time and state of the last fused pose (or of the oldest time still kept).
    anchor: Option<(u64, Kinematic)>,
    newest_ns: Option<u64>,
    newest_capture: Option<u64>,
    gated_run: u32,
    last_gated: Option<Vector3<f64>>,
}

impl LatencyKalman {
    pub fn new(params: KalmanParams) -> Self {
        Self {
            params,
            history: CommandHistory::new(),
            anchor: None,
            newest_ns: None,
            newest_capture: None,
            gated_run: 0,
            last_gated: None,
        }
    }

    fn history_ns(&self) -> u64 {
        (self.params.history_s * 1e9) as u64
    }

    fn note_time(&mut self, t_ns: u64) {
        self.newest_ns = Some(self.newest_ns.map_or(t_ns, |n| n.max(t_ns)));
    }

    fn restart(&mut self, fix: &PositionFix) -> FuseResult {
        self.anchor = Some((fix.capture_ns, Kinematic::start(fix, &self.params)));
        self.newest_capture = Some(fix.capture_ns);
        self.gated_run = 0;
        self.last_gated = None;
        self.note_time(fix.capture_ns);
        self.history.prune_before(fix.capture_ns);
        FuseResult {
            fusion: Fusion::Initialised,
            innovation: None,
        }
    }

    /// Standard deviation of the position estimate at the anchor, per axis (tests,
    /// telemetry).
    pub fn anchor_position_sigma(&self) -> Option<Vector3<f64>> {
        self.anchor.map(|(_, k)| {
            Vector3::new(
                k.p[0][(0, 0)].sqrt(),
                k.p[1][(0, 0)].sqrt(),
                k.p[2][(0, 0)].sqrt(),
            )
        })
    }
}

impl VelocityEstimator for LatencyKalman {
    fn record_acceleration(&mut self, t_ns: u64, accel: Vector3<f64>) {
        self.history.record(t_ns, accel);
        self.note_time(t_ns);
    }

    fn record_velocity_step(&mut self, step: VelocityStep) {
        let sane = step.dv.iter().all(|v| v.is_finite() && v.abs() < 1e3)
            && step.time_variance_s2.is_finite()
            && (0.0..1.0).contains(&step.time_variance_s2);
        if !sane {
            return;
        }
        match &mut self.anchor {
            // Older than the anchor (a report later than the poses): the anchor state
            // takes the step at once, its position by the velocity change since.
            Some((t_anchor, k)) if step.t_ns <= *t_anchor => {
                let since = seconds_between(step.t_ns, *t_anchor);
                let dp = step.dv * since;
                for i in 0..3 {
                    k.x[i][0] -= dp[i];
                }
                k.apply_step(&step, Some(&self.params));
            }
            Some(_) => self.history.record_step(step),
            None => {}
        }
    }

    fn anchored(&self) -> Option<Estimate> {
        self.anchor.map(|(_, k)| Estimate {
            position: Vector3::new(k.x[0][0], k.x[1][0], k.x[2][0]),
            velocity: Vector3::new(k.x[0][1], k.x[1][1], k.x[2][1]),
            disturbance: Vector3::new(k.x[0][2], k.x[1][2], k.x[2][2]),
        })
    }

    fn fuse(&mut self, fix: &PositionFix) -> FuseResult {
        if !fix.is_sane() {
            return FuseResult {
                fusion: Fusion::Malformed,
                innovation: None,
            };
        }
        let Some((t_anchor, anchor)) = self.anchor else {
            return self.restart(fix);
        };
        if fix.capture_ns < t_anchor {
            return FuseResult {
                fusion: Fusion::Stale,
                innovation: None,
            };
        }
        let future_ns = (self.params.max_future_s * 1e9) as u64;
        if let Some(newest) = self.newest_ns {
            if fix.capture_ns > newest.saturating_add(future_ns) {
                return FuseResult {
                    fusion: Fusion::Future,
                    innovation: None,
                };
            }
        }
        if seconds_between(t_anchor, fix.capture_ns) > MAX_DEAD_RECKONING_S {
            return self.restart(fix);
        }
        let mut k = anchor;
        k.propagate_through(&self.history, t_anchor, fix.capture_ns, Some(&self.params));
        let mut innovation = Vector3::zeros();
        let mut s = Vector3::zeros();
        for i in 0..3 {
            innovation[i] = fix.position[i] - k.x[i][0];
            s[i] = k.p[i][(0, 0)] + fix.sigma[i].powi(2);
        }
        let d2: f64 = (0..3).map(|i| innovation[i].powi(2) / s[i]).sum();
        if !d2.is_finite() || d2 > self.params.gate_chi2 {
            let consistent = self
                .last_gated
                .is_some_and(|g| (g - fix.position).norm() <= self.params.restart_consistency_m);
            self.gated_run = if consistent { self.gated_run + 1 } else { 1 };
            self.last_gated = Some(fix.position);
            if self.gated_run >= self.params.gate_restart_after {
                // A run of mutually consistent refusals means the filter, not the
                // poses, is wrong (e.g. after a long blind spell): start again.
                return self.restart(fix);
            }
            return FuseResult {
                fusion: Fusion::Gated { mahalanobis2: d2 },
                innovation: Some(innovation),
            };
        }
        for i in 0..3 {
            let p = k.p[i];
            let gain = p.column(0) / s[i];
            k.x[i] += gain * innovation[i];
            let mut np = p - gain * p.row(0);
            np = 0.5 * (np + np.transpose());
            k.p[i] = np;
        }
        self.anchor = Some((fix.capture_ns, k));
        self.newest_capture = Some(fix.capture_ns);
        self.gated_run = 0;
        self.last_gated = None;
        self.note_time(fix.capture_ns);
        self.history.prune_before(fix.capture_ns);
        FuseResult {
            fusion: Fusion::Accepted { mahalanobis2: d2 },
            innovation: Some(innovation),
        }
    }

    fn estimate(&mut self, now_ns: u64) -> Option<Estimate> {
        self.note_time(now_ns);
        let (t_anchor, mut anchor) = self.anchor?;
        if seconds_between(t_anchor, now_ns) > MAX_DEAD_RECKONING_S {
            self.anchor = None;
            return None;
        }
        // Keep the anchor within the history window so propagation cost and memory
        // stay bounded while no pose arrives; older captures become Stale.
        let oldest = now_ns.saturating_sub(self.history_ns());
        let t_anchor = if oldest > t_anchor {
            anchor.propagate_through(&self.history, t_anchor, oldest, Some(&self.params));
            self.anchor = Some((oldest, anchor));
            self.history.prune_before(oldest);
            oldest
        } else {
            t_anchor
        };
        let mut k = anchor;
        k.propagate_through(&self.history, t_anchor, now_ns, None);
        Some(Estimate {
            position: Vector3::new(k.x[0][0], k.x[1][0], k.x[2][0]),
            velocity: Vector3::new(k.x[0][1], k.x[1][1], k.x[2][1]),
            disturbance: Vector3::new(k.x[0][2], k.x[1][2], k.x[2][2]),
        })
        .filter(|e| {
            e.position
                .iter()
                .chain(e.velocity.iter())
                .chain(e.disturbance.iter())
                .all(|v| v.is_finite())
        })
        .or_else(|| {
            // Unreachable with sane inputs; a filter that went non-finite forgets.
            self.anchor = None;
            None
        })
    }

    fn newest_capture_ns(&self) -> Option<u64> {
        self.newest_capture
    }

    fn reset(&mut self) {
        *self = Self::new(self.params);
    }
}
