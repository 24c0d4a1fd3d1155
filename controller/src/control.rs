//! The position loop: a PID on the position error relative to T, with the velocity
//! from the state estimator, the estimated disturbance cancelled, and feed-forward of
//! the setpoint's velocity and of the carrier's acceleration (the relative dynamics
//! are p_rel'' = a_vehicle - a_carrier, so the vehicle must add the carrier's
//! acceleration to follow it).
//!
//! Default gains (x500, 20 Hz poses, 50-100 ms latency compensated by the filter):
//! horizontal kp = 9 /s^2, kd = 5 /s (natural frequency 3 rad/s, damping 0.83),
//! vertical kp = 12, kd = 6 (3.5 rad/s, 0.87). The filter's prediction to now removes
//! most of the pose latency from the loop, so the bandwidth is bounded by the
//! autopilot's attitude response (PX4 defaults: half a tilt step in ~0.145 s, about
//! 10 rad/s) and by how late a gust is seen; 12 /s^2 already rang on vehicle-sim at
//! 100 ms latency. ki = 1 /s^3 only trims what the filter's disturbance state leaves.
//! Anti-windup: the integral is clamped and frozen while
//! the output saturates.

use crate::attitude::{attitude_from_acceleration, AttitudeThrust, ThrustLimits};
use crate::config::ControlConfig;
use nalgebra::{UnitQuaternion, Vector3};

/// Longest interval integrated at once, s (a late step does not kick the integral).
const MAX_DT_S: f64 = 0.1;

/// What the loop tracks this step (everything relative to T, T axes, CoG).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopInput {
    /// Estimated CoG position and velocity, and the disturbance acceleration.
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub disturbance: Vector3<f64>,
    pub position_setpoint: Vector3<f64>,
    pub velocity_setpoint: Vector3<f64>,
    /// false: velocity-only control (blind hold), no position or integral action.
    pub position_feedback: bool,
    /// Acceleration to add in the world: carrier acceleration, drag compensation.
    pub feedforward: Vector3<f64>,
    /// Body heading, rad.
    pub heading: f64,
}

/// The loop's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopOutput {
    pub attitude: UnitQuaternion<f64>,
    pub thrust_n: f64,
    /// The commanded acceleration relative to T, without the disturbance: what the
    /// state estimator should predict with (its own disturbance state adds the rest).
    pub relative_accel: Vector3<f64>,
    pub saturated: bool,
}

/// See the module documentation.
#[derive(Debug, Clone)]
pub struct PositionController {
    gains: ControlConfig,
    limits: ThrustLimits,
    integral: Vector3<f64>,
    last_ns: Option<u64>,
}

impl PositionController {
    pub fn new(gains: ControlConfig, limits: ThrustLimits) -> Self {
        Self {
            gains,
            limits,
            integral: Vector3::zeros(),
            last_ns: None,
        }
    }

    /// Clears the integral (new target, after a blind spell).
    pub fn reset(&mut self) {
        self.integral = Vector3::zeros();
        self.last_ns = None;
    }

    pub fn limits(&self) -> &ThrustLimits {
        &self.limits
    }

    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    pub fn update(&mut self, now_ns: u64, input: &LoopInput) -> LoopOutput {
        let g = &self.gains;
        let dt = self.last_ns.map_or(0.0, |t| {
            (now_ns.saturating_sub(t) as f64 * 1e-9).min(MAX_DT_S)
        });
        self.last_ns = Some(now_ns);
        let kp = Vector3::new(g.kp_xy, g.kp_xy, g.kp_z);
        let kd = Vector3::new(g.kd_xy, g.kd_xy, g.kd_z);
        let ki = Vector3::new(g.ki_xy, g.ki_xy, g.ki_z);
        let e = input.position_setpoint - input.position;
        let ev = input.velocity_setpoint - input.velocity;
        let mut relative = kd.component_mul(&ev) - input.disturbance;
        if input.position_feedback {
            relative += kp.component_mul(&e) + self.integral;
        }
        let world = relative + input.feedforward;
        let AttitudeThrust {
            attitude,
            thrust_n,
            achieved,
            saturated,
        } = attitude_from_acceleration(&world, input.heading, &self.limits);
        // Conditional integration: only while the output is not saturated.
        if input.position_feedback && !saturated && dt > 0.0 && e.iter().all(|v| v.is_finite()) {
            let lim = g.integral_limit;
            self.integral = (self.integral + ki.component_mul(&e) * dt).map(|v| v.clamp(-lim, lim));
        }
        LoopOutput {
            attitude,
            thrust_n,
            relative_accel: achieved - input.feedforward,
            saturated,
        }
    }
}
