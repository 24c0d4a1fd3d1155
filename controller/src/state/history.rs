//! The short history of commanded accelerations the Kalman filter re-propagates
//! through when a delayed pose arrives: the pose is fused at its capture time and the
//! state carried forward to now with what the vehicle was actually told to do.

use nalgebra::Vector3;
use std::collections::VecDeque;

/// Hard bound on stored entries, whatever the step rate: memory stays bounded even
/// if the caller steps at MHz or never prunes.
const MAX_ENTRIES: usize = 8192;

/// A step of T's velocity (a carrier's reversal seen in its reports): at `t_ns` the
/// velocity relative to T changes by `-dv`. Kept apart from the accelerations because
/// an instant reversal is an impulse no piecewise-constant acceleration can carry,
/// and because it is learnt from the carrier at once while the poses that see it
/// arrive a latency later: they must be predicted with it, or they are gated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityStep {
    pub t_ns: u64,
    /// Change of T's velocity, T axes, m/s.
    pub dv: Vector3<f64>,
    /// Variance of the step's time, s^2 (it happened somewhere between two reports).
    pub time_variance_s2: f64,
}

/// Piecewise-constant accelerations: entry (t, a) holds from t to the next entry;
/// and the velocity steps of T, in time order.
#[derive(Debug, Clone, Default)]
pub struct CommandHistory {
    entries: VecDeque<(u64, Vector3<f64>)>,
    steps: VecDeque<VelocityStep>,
}

impl CommandHistory {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `accel` from `t_ns` on. A stamp older than the newest is ignored (time
    /// does not run backwards); an equal stamp replaces. Non-finite values are stored
    /// as zero so they cannot poison a propagation.
    pub fn record(&mut self, t_ns: u64, accel: Vector3<f64>) {
        let accel = if accel.iter().all(|v| v.is_finite()) {
            accel
        } else {
            Vector3::zeros()
        };
        match self.entries.back_mut() {
            Some((t, a)) if *t == t_ns => *a = accel,
            Some((t, _)) if *t > t_ns => {}
            _ => self.entries.push_back((t_ns, accel)),
        }
        while self.entries.len() > MAX_ENTRIES {
            self.entries.pop_front();
        }
    }

    /// Records a step of T's velocity. Non-finite values or a step older than the
    /// newest step are ignored (reports come in order); sorted insertion is not needed.
    pub fn record_step(&mut self, step: VelocityStep) {
        let finite = step.dv.iter().all(|v| v.is_finite())
            && step.time_variance_s2.is_finite()
            && step.time_variance_s2 >= 0.0;
        if !finite || self.steps.back().is_some_and(|b| b.t_ns > step.t_ns) {
            return;
        }
        self.steps.push_back(step);
        while self.steps.len() > MAX_ENTRIES {
            self.steps.pop_front();
        }
    }

    /// The velocity steps with `from < t_ns <= to`, in order.
    pub fn steps_in(&self, from: u64, to: u64) -> impl Iterator<Item = VelocityStep> + '_ {
        self.steps
            .iter()
            .copied()
            .filter(move |s| s.t_ns > from && s.t_ns <= to)
    }

    /// Drops entries wholly before `t_ns` (keeps the one in force at `t_ns`), and the
    /// velocity steps at or before `t_ns` (a state at `t_ns` already includes them).
    pub fn prune_before(&mut self, t_ns: u64) {
        while self.entries.len() >= 2 && self.entries[1].0 <= t_ns {
            self.entries.pop_front();
        }
        while self.steps.front().is_some_and(|s| s.t_ns <= t_ns) {
            self.steps.pop_front();
        }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Newest stamp recorded.
    pub fn newest_ns(&self) -> Option<u64> {
        self.entries.back().map(|e| e.0)
    }

    /// Calls `f(dt_s, accel)` for each constant piece covering [from, to], in order.
    /// Before the first entry the acceleration is taken as zero.
    pub fn for_each_piece(&self, from: u64, to: u64, mut f: impl FnMut(f64, Vector3<f64>)) {
        if to <= from {
            return;
        }
        let mut t = from;
        let mut current = Vector3::zeros();
        for &(ti, ai) in &self.entries {
            if ti <= t {
                current = ai;
                continue;
            }
            if ti >= to {
                break;
            }
            f(super::seconds_between(t, ti), current);
            t = ti;
            current = ai;
        }
        f(super::seconds_between(t, to), current);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_cover_the_interval_with_the_acceleration_in_force() {
        let mut h = CommandHistory::new();
        h.record(100, Vector3::x());
        h.record(200, Vector3::y());
        h.record(300, Vector3::z());
        let mut got = Vec::new();
        h.for_each_piece(150, 350, |dt, a| got.push((dt, a)));
        assert_eq!(got.len(), 3);
        assert!((got[0].0 - 50e-9).abs() < 1e-18 && got[0].1 == Vector3::x());
        assert!((got[1].0 - 100e-9).abs() < 1e-18 && got[1].1 == Vector3::y());
        assert!((got[2].0 - 50e-9).abs() < 1e-18 && got[2].1 == Vector3::z());
        let total: f64 = got.iter().map(|p| p.0).sum();
        assert!((total - 200e-9).abs() < 1e-18);
    }

    #[test]
    fn backwards_stamps_and_non_finite_values_cannot_corrupt() {
        let mut h = CommandHistory::new();
        h.record(100, Vector3::x());
        h.record(50, Vector3::y());
        h.record(200, Vector3::new(f64::NAN, 0.0, 0.0));
        assert_eq!(h.len(), 2);
        h.for_each_piece(0, 300, |_, a| assert!(a.iter().all(|v| v.is_finite())));
        h.prune_before(250);
        assert_eq!(h.len(), 1);
    }
}
