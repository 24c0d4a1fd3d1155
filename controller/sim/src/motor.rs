//! Four motors as first-order lags on rotor speed, faster up than down, as the
//! `MulticopterMotorModel` of Gazebo does: an ESC drives the motor up hard but can only
//! let it coast down against propeller drag.
use crate::params::QuadrotorParams;

/// Rotor speeds (rad/s) of the four motors, in PX4 order.
#[derive(Debug, Clone, PartialEq)]
pub struct Motors {
    speeds: [f64; 4],
    tau_up: f64,
    tau_down: f64,
    max: f64,
}

impl Motors {
    /// Motors of `params`, all spinning at `speed` (clamped to [0, max]).
    pub fn new(params: &QuadrotorParams, speed: f64) -> Self {
        let max = params.max_rotor_speed;
        Self {
            speeds: [clamp_speed(speed, max); 4],
            tau_up: params.time_constant_up_s,
            tau_down: params.time_constant_down_s,
            max,
        }
    }

    /// Current rotor speeds, rad/s.
    pub fn speeds(&self) -> [f64; 4] {
        self.speeds
    }

    /// Advance by `dt_s` towards the commanded speeds (held over the step), with the
    /// exact solution of the lag so the result does not depend on the step size.
    pub fn step(&mut self, commands: [f64; 4], dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        for (w, &c) in self.speeds.iter_mut().zip(commands.iter()) {
            let c = clamp_speed(c, self.max);
            let tau = if c > *w { self.tau_up } else { self.tau_down };
            let alpha = 1.0 - (-dt_s / tau).exp();
            *w += (c - *w) * alpha;
        }
    }
}

/// A command outside [0, max] or not a number is read as the nearest bound (NaN: off).
fn clamp_speed(c: f64, max: f64) -> f64 {
    if c.is_nan() {
        0.0
    } else {
        c.clamp(0.0, max)
    }
}
