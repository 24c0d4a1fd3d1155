//! The autopilot's inner loop, after PX4's `mc_att_control` and `mc_rate_control`:
//! a quaternion attitude P controller that tilts first and turns (yaw) second, giving a
//! body-rate setpoint; a rate PID (derivative on the measured rate, filtered) giving a
//! normalised torque that is scaled to N m for this airframe. Setpoints come like
//! MAVLink SET_ATTITUDE_TARGET; when they stop coming the autopilot levels and sinks.
//!
//! Gains are PX4's parameter defaults (MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8;
//! MC_ROLLRATE_P/I/D = 0.15/0.2/0.003, same for pitch; MC_YAWRATE_P/I = 0.2/0.1;
//! MC_RR_INT_LIM 0.3; MC_ROLLRATE_MAX = MC_PITCHRATE_MAX = 220 deg/s, MC_YAWRATE_MAX
//! 200 deg/s; IMU_DGYRO_CUTOFF 30 Hz). PX4's rate output is normalised torque; the
//! scale to N m (3.0 N m roll/pitch, 1.6 N m yaw) is chosen here so that the x500's
//! rate loop has a ~20 rad/s (roll/pitch) and ~8 rad/s (yaw) crossover, about three
//! times its attitude loop, as a tuned PX4 vehicle has.
use crate::params::GRAVITY;
use crate::rigid_body::BodyState;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// An attitude and thrust setpoint, as MAVLink SET_ATTITUDE_TARGET carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeTarget {
    /// Desired R_TB: the body in T axes (W axes turned by the carrier's heading).
    pub attitude: UnitQuaternion<f64>,
    /// Desired collective thrust, N.
    pub thrust_n: f64,
}

/// Gains and limits of the inner loop (PX4 units: rate gains act on normalised torque).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutopilotGains {
    /// Attitude P gain per axis (roll, pitch, yaw), 1/s.
    pub attitude_p: Vector3<f64>,
    /// Rate P gain per axis, normalised torque per rad/s.
    pub rate_p: Vector3<f64>,
    /// Rate I gain per axis, normalised torque per rad.
    pub rate_i: Vector3<f64>,
    /// Rate D gain per axis, normalised torque per rad/s^2.
    pub rate_d: Vector3<f64>,
    /// Integrator limit per axis, normalised torque.
    pub rate_integrator_limit: Vector3<f64>,
    /// Body-rate setpoint limit per axis, rad/s.
    pub max_rate: Vector3<f64>,
    /// Torque per unit normalised torque per axis, N m.
    pub torque_scale_nm: Vector3<f64>,
    /// Cut-off of the derivative's low-pass filter, Hz.
    pub derivative_cutoff_hz: f64,
    /// Age after which a setpoint is stale and the failsafe takes over, s.
    pub setpoint_timeout_s: f64,
    /// Sink rate the failsafe holds, m/s.
    pub failsafe_descent_mps: f64,
    /// Gain of the failsafe's vertical-speed loop, 1/s.
    pub failsafe_speed_gain: f64,
}

impl Default for AutopilotGains {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            attitude_p: Vector3::new(6.5, 6.5, 2.8),
            rate_p: Vector3::new(0.15, 0.15, 0.2),
            rate_i: Vector3::new(0.2, 0.2, 0.1),
            rate_d: Vector3::new(0.003, 0.003, 0.0),
            rate_integrator_limit: Vector3::new(0.3, 0.3, 0.3),
            max_rate: Vector3::new(220.0 * deg, 220.0 * deg, 200.0 * deg),
            torque_scale_nm: Vector3::new(3.0, 3.0, 1.6),
            derivative_cutoff_hz: 30.0,
            setpoint_timeout_s: 0.5,
            failsafe_descent_mps: 0.3,
            failsafe_speed_gain: 2.0,
        }
    }
}

/// The body-rate setpoint (B, rad/s) that turns `q` (R_WB) towards `qd`, PX4 style:
/// the thrust axis is aligned first at full gain, the yaw about it at the yaw gain's
/// share, so a large yaw error never tilts the vehicle.
pub fn rate_setpoint(
    q: &UnitQuaternion<f64>,
    qd: &UnitQuaternion<f64>,
    gains: &AutopilotGains,
) -> Vector3<f64> {
    let e_z = q * Vector3::z();
    let e_z_d = qd * Vector3::z();
    let qd_red = match UnitQuaternion::rotation_between(&e_z, &e_z_d) {
        Some(r) => r * q,
        None => *qd, // thrust axes opposite: no preferred tilt, go straight for qd
    };
    let yaw_w = if gains.attitude_p.x > 0.0 {
        (gains.attitude_p.z / gains.attitude_p.x).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut mix = (qd_red.inverse() * qd).into_inner();
    if mix.w < 0.0 {
        mix = -mix;
    }
    let w = mix.w.clamp(-1.0, 1.0);
    let z = mix.k.clamp(-1.0, 1.0);
    let yaw_part = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        (yaw_w * w.acos()).cos(),
        0.0,
        0.0,
        (yaw_w * z.asin()).sin(),
    ));
    let qd_mixed = qd_red * yaw_part;
    let mut qe = (q.inverse() * qd_mixed).into_inner();
    if qe.w < 0.0 {
        qe = -qe;
    }
    let gain = Vector3::new(gains.attitude_p.x, gains.attitude_p.y, gains.attitude_p.z);
    let sp = (2.0 * qe.imag()).component_mul(&gain);
    Vector3::from_fn(|i, _| sp[i].clamp(-gains.max_rate[i], gains.max_rate[i]))
}

/// What the autopilot asks of the motors: collective thrust and body torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    /// Collective thrust, N.
    pub thrust_n: f64,
    /// Body torque, N m.
    pub torque_nm: Vector3<f64>,
    /// Whether the failsafe produced this demand.
    pub failsafe: bool,
}

/// The inner loop's state.
#[derive(Debug, Clone)]
pub struct Autopilot {
    gains: AutopilotGains,
    weight_n: f64,
    mass_kg: f64,
    target: AttitudeTarget,
    target_t_s: f64,
    integrator: Vector3<f64>,
    last_rates: Option<Vector3<f64>>,
    accel_filtered: Vector3<f64>,
}

impl Autopilot {
    /// An autopilot for a vehicle of `mass_kg`, holding `initial` as if received at `t_s`.
    pub fn new(gains: AutopilotGains, mass_kg: f64, initial: AttitudeTarget, t_s: f64) -> Self {
        Self {
            gains,
            weight_n: mass_kg * GRAVITY,
            mass_kg,
            target: initial,
            target_t_s: t_s,
            integrator: Vector3::zeros(),
            last_rates: None,
            accel_filtered: Vector3::zeros(),
        }
    }

    /// Take a setpoint stamped `t_s`. A non-finite thrust or time, or a quaternion that
    /// cannot be normalised, is refused (returns false) and the old setpoint stays.
    pub fn set_target(&mut self, target: AttitudeTarget, t_s: f64) -> bool {
        let q = target.attitude.into_inner();
        let n = q.norm();
        if !(t_s.is_finite() && target.thrust_n.is_finite() && n.is_finite() && n > 1e-9) {
            return false;
        }
        self.target = AttitudeTarget {
            attitude: UnitQuaternion::new_normalize(q),
            thrust_n: target.thrust_n.max(0.0),
        };
        self.target_t_s = t_s;
        true
    }

    /// Whether the setpoint is stale at `t_s`.
    pub fn is_stale(&self, t_s: f64) -> bool {
        t_s - self.target_t_s > self.gains.setpoint_timeout_s
    }

    /// Forget the rate integrators (PX4 does this while landed).
    pub fn reset_integrators(&mut self) {
        self.integrator = Vector3::zeros();
    }

    /// One control update at `t_s` over `dt_s`: `body` is the vehicle's state, `r_wt` the
    /// rotation of T in W (setpoints are in T axes).
    pub fn update(
        &mut self,
        t_s: f64,
        dt_s: f64,
        body: &BodyState,
        r_wt: &UnitQuaternion<f64>,
    ) -> Demand {
        let failsafe = self.is_stale(t_s);
        let (qd, thrust) = if failsafe {
            let r = body.attitude.to_rotation_matrix();
            let yaw = r[(1, 0)].atan2(r[(0, 0)]);
            let level = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
            let a = self.gains.failsafe_speed_gain
                * (-self.gains.failsafe_descent_mps - body.velocity.z);
            let t = (self.weight_n + self.mass_kg * a).clamp(0.5 * self.weight_n, self.weight_n);
            (level, t)
        } else {
            (r_wt * self.target.attitude, self.target.thrust_n)
        };
        let rate_sp = rate_setpoint(&body.attitude, &qd, &self.gains);
        let torque = self.rate_control(&rate_sp, &body.rates, dt_s);
        Demand {
            thrust_n: thrust,
            torque_nm: torque,
            failsafe,
        }
    }

    fn rate_control(
        &mut self,
        rate_sp: &Vector3<f64>,
        rates: &Vector3<f64>,
        dt_s: f64,
    ) -> Vector3<f64> {
        let g = &self.gains;
        let e = rate_sp - rates;
        if let Some(last) = self.last_rates {
            let raw = (rates - last) / dt_s;
            let alpha = 1.0 - (-2.0 * std::f64::consts::PI * g.derivative_cutoff_hz * dt_s).exp();
            self.accel_filtered += (raw - self.accel_filtered) * alpha;
        }
        self.last_rates = Some(*rates);
        let u = g.rate_p.component_mul(&e) + self.integrator
            - g.rate_d.component_mul(&self.accel_filtered);
        // PX4's integrator: weaker for large errors (so it does not wind up in flips).
        let limit_rate = 400f64.to_radians();
        for i in 0..3 {
            let f = (1.0 - (e[i] / limit_rate).powi(2)).max(0.0);
            let lim = g.rate_integrator_limit[i];
            self.integrator[i] =
                (self.integrator[i] + f * g.rate_i[i] * e[i] * dt_s).clamp(-lim, lim);
        }
        let torque = u.component_mul(&g.torque_scale_nm);
        // A non-finite state never reaches the motors.
        torque.map(|x| if x.is_finite() { x } else { 0.0 })
    }
}
