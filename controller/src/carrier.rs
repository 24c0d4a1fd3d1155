//! Tracking the carrier the target rides on. The camera only sees the vehicle relative
//! to T, so a carrier that accelerates (reverses) shows up as a disturbance the loop
//! would notice only after the pose latency. The carrier's own velocity reports give
//! its acceleration directly; it is fed forward, and the relative-pose filter's
//! disturbance state absorbs what the reports get wrong (their delay, their noise):
//! that is how the reports and the relative pose are fused. The velocity itself only
//! matters through the vehicle's air-relative drag (vehicle velocity in W = carrier
//! velocity + velocity relative to T).

use crate::config::CarrierConfig;
use nalgebra::{Rotation3, Vector3};

/// Reports faster than this are refused as faulty, m/s.
const MAX_SPEED: f64 = 50.0;
/// Reports closer than this in time are not differentiated, s.
const MIN_DT_S: f64 = 1e-3;
/// Reports further apart than this restart the acceleration estimate, s.
const MAX_DT_S: f64 = 1.0;
/// Slower than this the carrier counts as standing: no direction, no reversal, m/s.
const MIN_MOVING_SPEED: f64 = 0.05;
/// Sanity bound of the carrier's acceleration as the estimator sees it, m/s^2 (a
/// reversal of 0.6 m/s within one 20 ms report is 30 m/s^2).
const MAX_KINEMATIC_ACCEL: f64 = 100.0;

/// Why a carrier report was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CarrierError {
    #[error("carrier velocity not finite or faster than {MAX_SPEED} m/s")]
    Malformed,
    #[error("carrier report older than the newest")]
    OutOfOrder,
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct CarrierTracker {
    cfg: CarrierConfig,
    r_tw: Rotation3<f64>,
    last: Option<(u64, Vector3<f64>)>,
    accel: Vector3<f64>,
    /// Direction of the newest report faster than `MIN_MOVING_SPEED`.
    heading: Option<Vector3<f64>>,
    /// Times of the last two reversals (the newest second), ns.
    reversals: [Option<u64>; 2],
}

impl CarrierTracker {
    pub fn new(cfg: CarrierConfig) -> Self {
        Self {
            cfg,
            r_tw: Rotation3::from_axis_angle(&Vector3::z_axis(), -cfg.yaw_in_world_rad),
            last: None,
            accel: Vector3::zeros(),
            heading: None,
            reversals: [None, None],
        }
    }

    /// The newest accepted report: its time and the velocity in T axes.
    pub fn last_report(&self) -> Option<(u64, Vector3<f64>)> {
        self.last
    }

    /// Time of the newest reversal (the direction of travel turned by more than a
    /// right angle between two moving reports), ns.
    pub fn last_reversal_ns(&self) -> Option<u64> {
        self.reversals[1]
    }

    /// When the next reversal is due if the carrier keeps shuttling as it did (the
    /// interval between its last two reversals), ns; None before two were seen.
    pub fn next_reversal_ns(&self) -> Option<u64> {
        let [Some(a), Some(b)] = self.reversals else {
            return None;
        };
        Some(b.saturating_add(b.saturating_sub(a)))
    }

    fn note_direction(&mut self, t_ns: u64, v: Vector3<f64>) {
        let speed = v.norm();
        if speed < MIN_MOVING_SPEED {
            return;
        }
        let dir = v / speed;
        if self.heading.is_some_and(|h| h.dot(&dir) < 0.0) {
            self.reversals = [self.reversals[1], Some(t_ns)];
        }
        self.heading = Some(dir);
    }

    /// One report: carrier velocity in W at `t_ns`. Returns the velocity change (T
    /// axes) when it came as a step (faster than `step_accel`): such a change is not
    /// an acceleration to feed forward, the caller shapes it (`transient`).
    pub fn on_report(
        &mut self,
        t_ns: u64,
        velocity_w: Vector3<f64>,
    ) -> Result<Option<Vector3<f64>>, CarrierError> {
        if !velocity_w.iter().all(|v| v.is_finite()) || velocity_w.norm() > MAX_SPEED {
            return Err(CarrierError::Malformed);
        }
        let v = self.r_tw * velocity_w;
        let mut step = None;
        match self.last {
            Some((t, _)) if t_ns < t => return Err(CarrierError::OutOfOrder),
            Some((t, v_prev)) => {
                let dt = t_ns.saturating_sub(t) as f64 * 1e-9;
                if dt < MIN_DT_S {
                    return Ok(None);
                }
                let raw = (v - v_prev) / dt;
                if dt > MAX_DT_S {
                    self.accel = Vector3::zeros();
                } else if raw.norm() > self.cfg.step_accel {
                    // A step: the smooth estimate keeps what it had before it.
                    step = Some(v - v_prev);
                } else {
                    // First-order low-pass: reports are differentiated, so their noise
                    // would otherwise go straight into the thrust.
                    let alpha = dt / (self.cfg.accel_tau_s + dt);
                    let lim = MAX_KINEMATIC_ACCEL;
                    self.accel =
                        (self.accel + alpha * (raw - self.accel)).map(|a| a.clamp(-lim, lim));
                }
            }
            None => {}
        }
        self.note_direction(t_ns, v);
        self.last = Some((t_ns, v));
        Ok(step)
    }

    fn fresh(&self, now_ns: u64) -> Option<(f64, Vector3<f64>)> {
        let (t, v) = self.last?;
        let age = now_ns.saturating_sub(t) as f64 * 1e-9;
        (age <= self.cfg.timeout_s).then_some((age, v))
    }

    /// Carrier velocity in T axes at `now_ns`, extrapolated over the report's age;
    /// zero without a fresh report.
    pub fn velocity(&self, now_ns: u64) -> Vector3<f64> {
        self.fresh(now_ns)
            .map_or(Vector3::zeros(), |(age, v)| v + self.accel * age)
    }

    /// Carrier acceleration in T axes to feed forward into the thrust, bounded by
    /// `max_accel`; zero without a fresh report.
    pub fn acceleration(&self, now_ns: u64) -> Vector3<f64> {
        let lim = self.cfg.max_accel;
        self.kinematic_acceleration(now_ns)
            .map(|a| a.clamp(-lim, lim))
    }

    /// Carrier acceleration in T axes as it moves the relative pose (unbounded by the
    /// airframe): what the state estimator subtracts; zero without a fresh report.
    pub fn kinematic_acceleration(&self, now_ns: u64) -> Vector3<f64> {
        self.fresh(now_ns).map_or(Vector3::zeros(), |_| self.accel)
    }

    pub fn reset(&mut self) {
        self.last = None;
        self.accel = Vector3::zeros();
        self.heading = None;
        self.reversals = [None, None];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed form: a carrier at v(t) = a t reports; the estimate converges to a.
    #[test]
    fn constant_acceleration_is_recovered_and_goes_stale() {
        let cfg = CarrierConfig::default();
        let mut c = CarrierTracker::new(cfg);
        let a = Vector3::new(0.8, -0.3, 0.0);
        for k in 0..100u64 {
            let t = k * 20_000_000;
            c.on_report(t, a * (t as f64 * 1e-9)).unwrap();
        }
        let now = 99 * 20_000_000;
        assert!((c.acceleration(now) - a).norm() < 1e-3);
        assert!((c.velocity(now) - a * (now as f64 * 1e-9)).norm() < 1e-3);
        let late = now + (cfg.timeout_s * 1e9) as u64 + 1;
        assert_eq!(c.acceleration(late), Vector3::zeros());
        assert_eq!(
            c.on_report(0, Vector3::zeros()),
            Err(CarrierError::OutOfOrder)
        );
        assert_eq!(
            c.on_report(now + 1, Vector3::new(f64::NAN, 0.0, 0.0)),
            Err(CarrierError::Malformed)
        );
    }

    /// A shuttle at 0.3 m/s reversing every 5 s (instantly): each reversal is dated
    /// at the report that first shows it, and the next is predicted one interval on.
    #[test]
    fn reversals_are_dated_and_the_next_predicted() {
        let mut c = CarrierTracker::new(CarrierConfig::default());
        let period_ns = 5_000_000_000u64;
        let v_at = |t: u64| {
            let k = (t + period_ns / 2) / period_ns;
            Vector3::new(0.0, if k.is_multiple_of(2) { 0.3 } else { -0.3 }, 0.0)
        };
        for k in 0..1300u64 {
            let t = k * 10_000_000;
            c.on_report(t, v_at(t)).unwrap();
            if t == 6_000_000_000 {
                assert_eq!(c.last_reversal_ns(), Some(2_500_000_000));
                assert_eq!(c.next_reversal_ns(), None);
            }
        }
        assert_eq!(c.last_reversal_ns(), Some(12_500_000_000));
        assert_eq!(c.next_reversal_ns(), Some(17_500_000_000));
        // Standing still is no reversal, nor is slowing down.
        let mut s = CarrierTracker::new(CarrierConfig::default());
        for (k, v) in [0.3, 0.1, 0.0, 0.01, 0.2].iter().enumerate() {
            s.on_report(k as u64 * 10_000_000, Vector3::new(*v, 0.0, 0.0))
                .unwrap();
        }
        assert_eq!(s.last_reversal_ns(), None);
    }

    /// An instant reversal comes back as a step and leaves the smooth acceleration as
    /// it was; a ramp within `step_accel` is an acceleration, not a step.
    #[test]
    fn instant_changes_are_steps_and_ramps_are_accelerations() {
        let cfg = CarrierConfig::default();
        let mut c = CarrierTracker::new(cfg);
        let ms = 1_000_000u64;
        assert_eq!(c.on_report(0, Vector3::new(0.0, 0.3, 0.0)), Ok(None));
        assert_eq!(c.on_report(10 * ms, Vector3::new(0.0, 0.3, 0.0)), Ok(None));
        let step = c.on_report(20 * ms, Vector3::new(0.0, -0.3, 0.0)).unwrap();
        assert!((step.unwrap() - Vector3::new(0.0, -0.6, 0.0)).norm() < 1e-12);
        assert_eq!(c.acceleration(20 * ms), Vector3::zeros());
        // 2 m/s^2 in 10 ms reports: 0.02 m/s a report, an acceleration.
        let mut r = CarrierTracker::new(cfg);
        for k in 0..50u64 {
            let v = 0.02 * k as f64;
            assert_eq!(
                r.on_report(k * 10 * ms, Vector3::new(v, 0.0, 0.0)),
                Ok(None)
            );
        }
        assert!((r.acceleration(490 * ms).x - 2.0).abs() < 0.05);
    }

    /// The carrier's yaw in W rotates its reports into T axes.
    #[test]
    fn reports_are_rotated_into_t() {
        let cfg = CarrierConfig {
            yaw_in_world_rad: std::f64::consts::FRAC_PI_2,
            ..CarrierConfig::default()
        };
        let mut c = CarrierTracker::new(cfg);
        c.on_report(0, Vector3::new(0.0, 1.0, 0.0)).unwrap();
        assert!((c.velocity(0) - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    }
}
