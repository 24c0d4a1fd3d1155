//! The relative trajectory after an abrupt step of the carrier's velocity (an
//! instant reversal). The vehicle cannot follow a velocity step: its velocity in
//! the world is unchanged the instant the carrier's turns, so relative to T it has
//! jumped by -dv. Left to the position loop, that jump is a large velocity error
//! at once followed by a growing position error: the loop saturates the tilt, winds
//! up and overshoots (swings of 0.2-0.4 m were measured on vehicle-sim at every
//! 0.6 m/s reversal, long enough to lose the target).
//!
//! Instead the jump is taken into the setpoint: an offset (position, velocity)
//! relative to the plan's setpoint that jumps with the vehicle, then returns to zero
//! as a critically damped second-order system whose acceleration is bounded by what
//! the airframe can give. The position loop tracks the offset setpoint with its
//! acceleration as feed-forward, so it only corrects what the shaping did not
//! predict. The offset is zero except after a step, so everything else the
//! controller does is unchanged.

use nalgebra::Vector3;

/// Longest integration step, s (the offset is advanced at every control step, which
/// may be 50 ms apart).
const MAX_SUBSTEP_S: f64 = 0.005;
/// Below both, the offset is over and set to exactly zero (m, m/s).
const DONE_POSITION_M: f64 = 1e-5;
const DONE_VELOCITY_M_S: f64 = 1e-4;
/// Steps dated further back than this are taken at the current time, s.
const MAX_BACKDATE_S: f64 = 0.5;

/// The offset at one instant: add `position` and `velocity` to the setpoints and
/// `acceleration` to the feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offset {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

impl Offset {
    pub const ZERO: Offset = Offset {
        position: Vector3::new(0.0, 0.0, 0.0),
        velocity: Vector3::new(0.0, 0.0, 0.0),
        acceleration: Vector3::new(0.0, 0.0, 0.0),
    };
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct StepTransient {
    /// Natural frequency of the return, rad/s.
    omega: f64,
    /// Bound on the offset's acceleration (norm), m/s^2.
    accel_max: f64,
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    acceleration: Vector3<f64>,
    last_ns: Option<u64>,
}

impl StepTransient {
    /// `omega` > 0 and `accel_max` > 0 (validated by the controller's config).
    pub fn new(omega: f64, accel_max: f64) -> Self {
        Self {
            omega,
            accel_max,
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            last_ns: None,
        }
    }

    /// The carrier's velocity (T axes) changed by `dv` at `t_ns`. Relative to T the
    /// vehicle's velocity changed by -dv then, and its position by -dv times the time
    /// since (the report arrives after the step).
    pub fn on_step(&mut self, t_ns: u64, dv: Vector3<f64>) {
        if !dv.iter().all(|v| v.is_finite()) {
            return;
        }
        let age = self
            .last_ns
            .map_or(0.0, |t| t.saturating_sub(t_ns) as f64 * 1e-9);
        let age = if age > MAX_BACKDATE_S { 0.0 } else { age };
        self.velocity -= dv;
        self.position -= dv * age;
    }

    /// True while an offset is being flown out.
    pub fn active(&self) -> bool {
        self.position != Vector3::zeros() || self.velocity != Vector3::zeros()
    }

    fn accel_of(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let w = self.omega;
        let a = -(w * w) * p - (2.0 * w) * v;
        let n = a.norm();
        if n > self.accel_max {
            a * (self.accel_max / n)
        } else {
            a
        }
    }

    /// The offset at `now_ns` (advanced from the previous call).
    pub fn advance(&mut self, now_ns: u64) -> Offset {
        let dt = self
            .last_ns
            .map_or(0.0, |t| now_ns.saturating_sub(t) as f64 * 1e-9)
            .min(1.0);
        self.last_ns = Some(now_ns.max(self.last_ns.unwrap_or(0)));
        if self.active() && dt > 0.0 {
            let n = (dt / MAX_SUBSTEP_S).ceil().max(1.0);
            let h = dt / n;
            for _ in 0..n as usize {
                // Semi-implicit Euler: stable for the stiff-ish return at any h here.
                let a = self.accel_of(&self.position, &self.velocity);
                self.velocity += a * h;
                self.position += self.velocity * h;
            }
            if self.position.norm() < DONE_POSITION_M && self.velocity.norm() < DONE_VELOCITY_M_S {
                self.position = Vector3::zeros();
                self.velocity = Vector3::zeros();
            }
        }
        self.acceleration = if self.active() {
            self.accel_of(&self.position, &self.velocity)
        } else {
            Vector3::zeros()
        };
        Offset {
            position: self.position,
            velocity: self.velocity,
            acceleration: self.acceleration,
        }
    }

    pub fn reset(&mut self) {
        self.position = Vector3::zeros();
        self.velocity = Vector3::zeros();
        self.acceleration = Vector3::zeros();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// A 0.6 m/s step: the offset starts with the vehicle's jump, moves out no
    /// further than the bounded-acceleration stopping distance allows (plus what a
    /// critically damped return adds), never exceeds the acceleration bound, and is
    /// exactly zero once flown out.
    #[test]
    fn a_reversal_is_flown_out_within_the_acceleration_bound() {
        let (omega, amax) = (4.0, 2.5);
        let mut t = StepTransient::new(omega, amax);
        t.advance(0);
        let dv = Vector3::new(0.0, -0.6, 0.0);
        t.on_step(0, dv);
        let first = t.advance(0);
        assert_eq!(first.velocity, Vector3::new(0.0, 0.6, 0.0));
        assert!((first.acceleration.norm() - amax).abs() < 1e-12);
        let mut peak: f64 = 0.0;
        let mut done_at = None;
        for k in 1..=1000u64 {
            let o = t.advance(k * 10 * MS);
            assert!(o.acceleration.norm() <= amax + 1e-12);
            assert_eq!(o.position.x, 0.0);
            peak = peak.max(o.position.y);
            if done_at.is_none() && !t.active() {
                done_at = Some(k);
            }
        }
        // Stopping distance at the bound: v^2 / (2 a) = 0.072 m.
        assert!(peak >= 0.6 * 0.6 / (2.0 * amax) * 0.9, "peak {peak}");
        assert!(peak < 0.12, "peak {peak}");
        let done = done_at.expect("flown out within 10 s");
        assert!(done < 400, "took {done} steps");
        assert_eq!(t.advance(10_001 * MS), Offset::ZERO);
    }

    /// A report that arrives after the step it shows: the position offset includes
    /// the drift since the step.
    #[test]
    fn a_late_report_backdates_the_position() {
        let mut t = StepTransient::new(4.0, 2.5);
        t.advance(100 * MS);
        t.on_step(80 * MS, Vector3::new(0.0, 0.5, 0.0));
        assert!((t.position.y - (-0.5 * 0.02)).abs() < 1e-12);
        assert!((t.velocity.y + 0.5).abs() < 1e-12);
    }

    /// Two opposite steps close together cancel in velocity; a non-finite step is
    /// ignored; reset clears.
    #[test]
    fn steps_add_and_bad_ones_are_ignored() {
        let mut t = StepTransient::new(4.0, 2.5);
        t.advance(0);
        t.on_step(0, Vector3::new(0.3, 0.0, 0.0));
        t.on_step(0, Vector3::new(-0.3, 0.0, 0.0));
        assert!(!t.active());
        t.on_step(0, Vector3::new(f64::NAN, 0.0, 0.0));
        assert!(!t.active());
        t.on_step(0, Vector3::new(0.0, 0.2, 0.0));
        assert!(t.active());
        t.reset();
        assert_eq!(t.advance(MS), Offset::ZERO);
    }
}
