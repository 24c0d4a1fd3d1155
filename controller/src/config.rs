//! The controller's configuration and the mission plan, as data. Every field has a
//! default tuned for a PX4 x500 flying on 20 Hz vision with 50-100 ms latency;
//! `validate` refuses values that would make the controller meaningless (and names
//! the field), so the rest of the crate can rely on them.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A configuration value outside what the controller can work with.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("config field `{field}`: {reason}")]
    Invalid { field: &'static str, reason: String },
}

/// What the mission does once the target is acquired.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanKind {
    /// Hover at the setpoint indefinitely.
    Hover,
    /// Hover `hover_s`, then descend to the surface and disarm.
    Land,
}

/// The mission.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Plan {
    /// Camera position in T to hover at (x, y, height), metres.
    pub setpoint: Vector3<f64>,
    /// Camera yaw (CONVENTIONS.md sense) to hold, rad.
    pub yaw: f64,
    /// Height of the landing surface above the target's Z = 0, metres.
    pub surface_height: f64,
    /// Seconds of hover before descending (Land).
    pub hover_s: f64,
    /// Descent speed of the setpoint, m/s.
    pub descent_rate: f64,
    pub kind: PlanKind,
}

impl Default for Plan {
    fn default() -> Self {
        Self {
            setpoint: Vector3::new(0.1575, 0.0597, 0.9),
            yaw: 0.0,
            surface_height: 0.60,
            hover_s: 3.0,
            descent_rate: 0.15,
            kind: PlanKind::Land,
        }
    }
}

/// Which velocity estimator feeds the position loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// Latency-compensated Kalman filter (position, velocity, disturbance).
    Kalman,
    /// The thesis's baseline: low-passed finite differences, no latency compensation.
    Butterworth,
}

/// Airframe and mounting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleConfig {
    pub mass_kg: f64,
    pub gravity: f64,
    /// Camera centre in the body frame (FLU), metres.
    pub t_bc: Vector3<f64>,
    /// Camera height above the bottom of the landing gear, metres.
    pub camera_above_gear: f64,
    /// Time constant of each of the two equal poles of the autopilot's attitude
    /// response, s: the filter predicts with the thrust direction lagging the command
    /// so. PX4 defaults (and vehicle-sim) reach half a tilt step in ~0.145 s: 0.086.
    pub attitude_tau_s: f64,
    /// Time constant of the collective thrust's response (motor spin-up), s: the
    /// vertical acceleration lags by this much.
    pub thrust_tau_s: f64,
    /// Linear drag per unit mass, 1/s (0: leave drag to the disturbance estimate).
    pub drag_per_s: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            mass_kg: 2.0,
            gravity: 9.80665,
            t_bc: Vector3::new(0.0, 0.0, -0.05),
            camera_above_gear: 0.10,
            attitude_tau_s: 0.086,
            thrust_tau_s: 0.02,
            drag_per_s: 0.0,
        }
    }
}

/// Position loop gains and actuator limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Horizontal position gain, 1/s^2 (natural frequency squared).
    pub kp_xy: f64,
    /// Horizontal velocity gain, 1/s.
    pub kd_xy: f64,
    /// Horizontal integral gain, 1/s^3 (small: the filter's disturbance state does most).
    pub ki_xy: f64,
    pub kp_z: f64,
    pub kd_z: f64,
    pub ki_z: f64,
    /// Bound on each integral term's acceleration, m/s^2 (anti-windup).
    pub integral_limit: f64,
    /// Largest tilt of the thrust axis from vertical, rad.
    pub tilt_max_rad: f64,
    pub thrust_min_n: f64,
    pub thrust_max_n: f64,
    /// Fastest the active setpoint moves towards the plan's (no yank on acquire), m/s.
    pub approach_speed: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            kp_xy: 9.0,
            kd_xy: 5.0,
            ki_xy: 1.0,
            kp_z: 12.0,
            kd_z: 6.0,
            ki_z: 1.0,
            integral_limit: 1.0,
            tilt_max_rad: 20f64.to_radians(),
            thrust_min_n: 2.0,
            thrust_max_n: 40.0,
            approach_speed: 0.4,
        }
    }
}

/// State estimation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    pub kind: EstimatorKind,
    /// White acceleration noise density, m^2/s^3.
    pub accel_noise: f64,
    /// Horizontal disturbance random-walk density, m^2/s^5: how fast gusts change.
    pub disturbance_noise: f64,
    /// Vertical disturbance random-walk density, m^2/s^5: the vertical disturbance
    /// (thrust model error, ground effect) changes far more slowly than gusts.
    pub disturbance_noise_z: f64,
    /// Position sigma of a vision pose without its own, and the floor of one with
    /// it, metres. A trade-off, measured: on the rendered 60 s hover the estimator's
    /// correlated errors (up to 1 mm in y at heading 0) make the hover wobble at
    /// 0.3 mm (RMS x / y 3.4 / 5.2 mm), not at 1 mm (3.5 / 3.8), but at 1 mm (and at
    /// 0.6 mm) the moving landing at 100 ms latency misses 2 cm or does not land.
    pub vision_sigma_m: f64,
    /// Position sigma of a reference pose without its own, and the floor of one
    /// with it, metres.
    pub reference_sigma_m: f64,
    /// Innovation gate: squared Mahalanobis distance (3 dof), e.g. 16.3 = p 0.001.
    pub gate_chi2: f64,
    /// Consecutive gated poses after which the filter restarts from the newest...
    pub gate_restart_after: u32,
    /// ...provided each lies within this of the previous gated one, metres.
    pub restart_consistency_m: f64,
    /// How long back poses may be captured and still be fused, s.
    pub history_s: f64,
    /// How far after the newest known time a capture stamp may lie, s.
    pub max_future_s: f64,
    /// Butterworth baseline: cutoff, Hz, and the nominal pose rate, Hz.
    pub butterworth_cutoff_hz: f64,
    pub pose_rate_hz: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            kind: EstimatorKind::Kalman,
            accel_noise: 0.001,
            disturbance_noise: 10.0,
            disturbance_noise_z: 0.01,
            vision_sigma_m: 0.0003,
            reference_sigma_m: 0.01,
            gate_chi2: 16.3,
            gate_restart_after: 4,
            restart_consistency_m: 0.05,
            history_s: 0.5,
            max_future_s: 0.5,
            butterworth_cutoff_hz: 3.0,
            pose_rate_hz: 20.0,
        }
    }
}

/// Mode transitions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModesConfig {
    /// Consecutive valid vision poses before the target counts as acquired.
    pub acquire_count: u32,
    /// No valid vision pose for this long: target lost, s.
    pub lost_timeout_s: f64,
    /// Lost for this long: climb, s.
    pub climb_timeout_s: f64,
    pub climb_rate: f64,
    /// Highest camera height a lost climb goes to, metres.
    pub climb_ceiling: f64,
    /// A reference pose younger than this steers, s.
    pub reference_timeout_s: f64,
    /// While vision steers, a reference is fused only once the newest vision pose is
    /// older than this, s (about two frame periods: one missed frame is no reason).
    pub reference_after_vision_s: f64,
    /// Blind hold: time constant of the last velocity estimate's decay, s.
    pub velocity_decay_s: f64,
    /// The setpoint descends only while the newest vision pose is younger than this
    /// (capture to now), s: a missing pose stops the descent at once, not after the
    /// lost timeout.
    pub descend_max_pose_age_s: f64,
    /// Descent cone: allowed horizontal error = r0 + k * height above touchdown.
    pub cone_r0: f64,
    pub cone_k: f64,
    /// The descending setpoint goes this far below the touchdown height, metres.
    pub press_depth: f64,
    /// Touchdown: measured above setpoint by this much, metres...
    pub touchdown_margin: f64,
    /// ...slower than this, m/s...
    pub touchdown_speed: f64,
    /// ...within this of the expected touchdown height, metres...
    pub touchdown_window: f64,
    /// (or, whatever the setpoint, within this of it: the gear is on the surface)...
    pub touchdown_on_surface: f64,
    /// ...for this long, s.
    pub touchdown_dwell_s: f64,
    /// Thrust ramp from the touchdown thrust to 0, s.
    pub spool_down_s: f64,
    /// The final stretch of a descent: the last this many metres above touchdown,
    /// entered only while the carrier is not reversing (see the next three). Above
    /// it, a reversal's excursion (up to the tilt limit: a foot 0.15 m out drops
    /// 5 cm at 20 degrees) does not reach the surface.
    pub commit_height: f64,
    /// After a carrier reversal the final stretch waits this long, s (the vehicle's
    /// excursion settles)...
    pub reversal_settle_s: f64,
    /// ...and it is not entered when the next reversal is due within this, s.
    pub reversal_lookahead_s: f64,
    /// A reversal due within this, or seen less than this ago, takes a descent in the
    /// final stretch back up to its top (`CarrierPhase::Abort`), s.
    pub reversal_abort_s: f64,
    /// With one reversal seen and the interval unknown, the final stretch waits up to
    /// this long after it for the next (which teaches the interval), s.
    pub reversal_learn_s: f64,
}

impl Default for ModesConfig {
    fn default() -> Self {
        Self {
            acquire_count: 5,
            lost_timeout_s: 0.4,
            climb_timeout_s: 2.0,
            climb_rate: 0.3,
            climb_ceiling: 2.5,
            reference_timeout_s: 0.3,
            reference_after_vision_s: 0.12,
            velocity_decay_s: 0.5,
            descend_max_pose_age_s: 0.17,
            cone_r0: 0.004,
            cone_k: 0.05,
            press_depth: 0.05,
            touchdown_margin: 0.02,
            touchdown_speed: 0.05,
            touchdown_window: 0.04,
            touchdown_on_surface: 0.005,
            touchdown_dwell_s: 0.15,
            spool_down_s: 0.3,
            commit_height: 0.08,
            reversal_settle_s: 1.5,
            reversal_lookahead_s: 1.5,
            reversal_abort_s: 0.4,
            reversal_learn_s: 10.0,
        }
    }
}

/// The carrier's velocity reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CarrierConfig {
    /// Heading of T's X axis in the world W (T is level and only translates), rad.
    pub yaw_in_world_rad: f64,
    /// Low-pass time constant of the differentiated reports, s.
    pub accel_tau_s: f64,
    /// Reports older than this are not fed forward, s.
    pub timeout_s: f64,
    /// Bound on the fed-forward acceleration, m/s^2.
    pub max_accel: f64,
    /// A change between two reports faster than this is a step (an instant
    /// reversal), m/s^2: it is not fed forward as an acceleration the airframe could
    /// not give, but shaped into the setpoint (`transient`).
    pub step_accel: f64,
    /// Uncertainty of when a velocity change of the reports really happened, s:
    /// the reporting chain's lag (a mocap bridge differentiates and low-passes the
    /// carrier's positions). The estimator widens its position by dv times this, so
    /// the first pose after a reversal corrects the position, not the velocity.
    pub step_time_sigma_s: f64,
    /// Natural frequency of the shaped return after a step, rad/s.
    pub step_omega: f64,
    /// Bound on the shaped return's acceleration, m/s^2 (below g tan(tilt_max), so
    /// the position loop keeps a margin to correct with).
    pub step_accel_max: f64,
}

impl Default for CarrierConfig {
    fn default() -> Self {
        Self {
            yaw_in_world_rad: 0.0,
            accel_tau_s: 0.05,
            timeout_s: 0.5,
            max_accel: 3.0,
            step_accel: 4.0,
            step_time_sigma_s: 0.03,
            step_omega: 4.0,
            step_accel_max: 2.5,
        }
    }
}

/// Everything the controller needs, with defaults.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    pub plan: Plan,
    pub vehicle: VehicleConfig,
    pub control: ControlConfig,
    pub estimator: EstimatorConfig,
    pub modes: ModesConfig,
    pub carrier: CarrierConfig,
}

fn check(field: &'static str, ok: bool, reason: &str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            field,
            reason: reason.to_string(),
        })
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    check(field, v.is_finite() && v > 0.0, "must be finite and > 0")
}

fn non_negative(field: &'static str, v: f64) -> Result<(), ConfigError> {
    check(field, v.is_finite() && v >= 0.0, "must be finite and >= 0")
}

fn within(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    check(
        field,
        v.is_finite() && v >= lo && v <= hi,
        &format!("must lie in [{lo}, {hi}]"),
    )
}

/// `v` in [0, `bound`], where the bound is another field's value.
fn up_to(field: &'static str, v: f64, bound_name: &str, bound: f64) -> Result<(), ConfigError> {
    check(
        field,
        v.is_finite() && v >= 0.0 && v <= bound,
        &format!("must lie in [0, {bound_name}]"),
    )
}

impl Plan {
    /// Camera height at which the gear touches the surface.
    pub fn touchdown_height(&self, camera_above_gear: f64) -> f64 {
        self.surface_height + camera_above_gear
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            "plan.setpoint",
            self.setpoint
                .iter()
                .all(|v| v.is_finite() && v.abs() < 100.0),
            "must be finite, within 100 m",
        )?;
        within(
            "plan.yaw",
            self.yaw,
            -std::f64::consts::PI,
            std::f64::consts::PI,
        )?;
        within("plan.surface_height", self.surface_height, -10.0, 10.0)?;
        non_negative("plan.hover_s", self.hover_s)?;
        within("plan.descent_rate", self.descent_rate, 0.01, 2.0)?;
        Ok(())
    }
}

impl ControllerConfig {
    /// Refuses the first field whose value the controller cannot work with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.plan.validate()?;
        let v = &self.vehicle;
        within("vehicle.mass_kg", v.mass_kg, 0.05, 100.0)?;
        within("vehicle.gravity", v.gravity, 1.0, 30.0)?;
        check(
            "vehicle.t_bc",
            v.t_bc.iter().all(|x| x.is_finite() && x.abs() < 2.0),
            "must be finite, within 2 m",
        )?;
        within("vehicle.camera_above_gear", v.camera_above_gear, 0.0, 2.0)?;
        within("vehicle.attitude_tau_s", v.attitude_tau_s, 0.0, 1.0)?;
        within("vehicle.thrust_tau_s", v.thrust_tau_s, 0.0, 1.0)?;
        within("vehicle.drag_per_s", v.drag_per_s, 0.0, 10.0)?;
        let c = &self.control;
        positive("control.kp_xy", c.kp_xy)?;
        positive("control.kd_xy", c.kd_xy)?;
        non_negative("control.ki_xy", c.ki_xy)?;
        positive("control.kp_z", c.kp_z)?;
        positive("control.kd_z", c.kd_z)?;
        non_negative("control.ki_z", c.ki_z)?;
        non_negative("control.integral_limit", c.integral_limit)?;
        within("control.tilt_max_rad", c.tilt_max_rad, 0.01, 1.2)?;
        non_negative("control.thrust_min_n", c.thrust_min_n)?;
        let hover = v.mass_kg * v.gravity;
        check(
            "control.thrust_min_n",
            c.thrust_min_n < hover,
            "must be below hover thrust",
        )?;
        check(
            "control.thrust_max_n",
            c.thrust_max_n.is_finite() && c.thrust_max_n > 1.1 * hover,
            "must be finite and above 1.1 x hover thrust",
        )?;
        positive("control.approach_speed", c.approach_speed)?;
        let e = &self.estimator;
        positive("estimator.accel_noise", e.accel_noise)?;
        positive("estimator.disturbance_noise", e.disturbance_noise)?;
        positive("estimator.disturbance_noise_z", e.disturbance_noise_z)?;
        positive("estimator.vision_sigma_m", e.vision_sigma_m)?;
        positive("estimator.reference_sigma_m", e.reference_sigma_m)?;
        within("estimator.gate_chi2", e.gate_chi2, 1.0, 1e6)?;
        check(
            "estimator.gate_restart_after",
            e.gate_restart_after >= 1,
            "must be >= 1",
        )?;
        positive("estimator.restart_consistency_m", e.restart_consistency_m)?;
        within("estimator.history_s", e.history_s, 0.05, 5.0)?;
        within("estimator.max_future_s", e.max_future_s, 0.0, 5.0)?;
        within("estimator.pose_rate_hz", e.pose_rate_hz, 1.0, 1000.0)?;
        check(
            "estimator.butterworth_cutoff_hz",
            e.butterworth_cutoff_hz.is_finite()
                && e.butterworth_cutoff_hz > 0.0
                && e.butterworth_cutoff_hz < 0.5 * e.pose_rate_hz,
            "must be > 0 and below half the pose rate",
        )?;
        let m = &self.modes;
        check("modes.acquire_count", m.acquire_count >= 1, "must be >= 1")?;
        within("modes.lost_timeout_s", m.lost_timeout_s, 0.01, 10.0)?;
        within("modes.climb_timeout_s", m.climb_timeout_s, 0.0, 60.0)?;
        within("modes.climb_rate", m.climb_rate, 0.01, 3.0)?;
        within("modes.climb_ceiling", m.climb_ceiling, 0.0, 100.0)?;
        within(
            "modes.reference_timeout_s",
            m.reference_timeout_s,
            0.0,
            10.0,
        )?;
        within(
            "modes.reference_after_vision_s",
            m.reference_after_vision_s,
            0.0,
            10.0,
        )?;
        positive("modes.velocity_decay_s", m.velocity_decay_s)?;
        within(
            "modes.descend_max_pose_age_s",
            m.descend_max_pose_age_s,
            0.01,
            10.0,
        )?;
        non_negative("modes.cone_r0", m.cone_r0)?;
        non_negative("modes.cone_k", m.cone_k)?;
        within("modes.press_depth", m.press_depth, 0.0, 0.5)?;
        check(
            "modes.touchdown_margin",
            m.touchdown_margin.is_finite()
                && m.touchdown_margin > 0.0
                && m.touchdown_margin < m.press_depth,
            "must be > 0 and below modes.press_depth",
        )?;
        positive("modes.touchdown_speed", m.touchdown_speed)?;
        positive("modes.touchdown_window", m.touchdown_window)?;
        up_to(
            "modes.touchdown_on_surface",
            m.touchdown_on_surface,
            "modes.touchdown_window",
            m.touchdown_window,
        )?;
        non_negative("modes.touchdown_dwell_s", m.touchdown_dwell_s)?;
        non_negative("modes.spool_down_s", m.spool_down_s)?;
        within("modes.commit_height", m.commit_height, 0.0, 1.0)?;
        within("modes.reversal_settle_s", m.reversal_settle_s, 0.0, 60.0)?;
        within(
            "modes.reversal_lookahead_s",
            m.reversal_lookahead_s,
            0.0,
            60.0,
        )?;
        within("modes.reversal_learn_s", m.reversal_learn_s, 0.0, 600.0)?;
        up_to(
            "modes.reversal_abort_s",
            m.reversal_abort_s,
            "modes.reversal_lookahead_s",
            m.reversal_lookahead_s,
        )?;
        let k = &self.carrier;
        within("carrier.yaw_in_world_rad", k.yaw_in_world_rad, -7.0, 7.0)?;
        within("carrier.accel_tau_s", k.accel_tau_s, 0.0, 5.0)?;
        positive("carrier.timeout_s", k.timeout_s)?;
        within("carrier.max_accel", k.max_accel, 0.0, 20.0)?;
        within("carrier.step_accel", k.step_accel, 0.1, 1e4)?;
        within("carrier.step_time_sigma_s", k.step_time_sigma_s, 0.0, 1.0)?;
        within("carrier.step_omega", k.step_omega, 0.1, 50.0)?;
        within("carrier.step_accel_max", k.step_accel_max, 0.1, 20.0)?;
        Ok(())
    }
}
