//! The world's configuration, loadable from TOML/JSON (unknown keys refused, missing
//! keys defaulted) and checked by `validate` before a `World` is built from it.
use crate::autopilot::AutopilotGains;
use crate::carrier::CarrierConfig;
use crate::mixer::Mixer;
use crate::params::{Mount, QuadrotorParams};
use crate::wind::WindConfig;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a configuration or a call was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// A configuration value is out of its physical range.
    #[error("invalid config: {field} = {value} ({why})")]
    InvalidConfig {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it should be.
        why: &'static str,
    },
    /// The rotor layout cannot produce independent thrust, roll, pitch and yaw.
    #[error("rotor layout gives no independent roll/pitch/yaw control")]
    DegenerateRotorLayout,
    /// A time step that is not finite, negative, or longer than allowed.
    #[error("bad time step {0} s (finite, >= 0, <= max_step_s)")]
    BadTimeStep(f64),
}

/// Where the vehicle starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialState {
    /// Camera optical centre in T, m.
    pub camera_in_target_m: Vector3<f64>,
    /// Heading: yaw of the body about Z_T from X_T, rad (0: level camera as CONVENTIONS).
    pub heading_rad: f64,
    /// Vehicle velocity in W, m/s.
    pub velocity_world_mps: Vector3<f64>,
    /// Start with the rotors at hover speed (true) or stopped (false).
    pub motors_spinning: bool,
}

impl Default for InitialState {
    fn default() -> Self {
        Self {
            camera_in_target_m: Vector3::new(0.1075, 0.1397, 1.2),
            heading_rad: 0.0,
            velocity_world_mps: Vector3::zeros(),
            motors_spinning: true,
        }
    }
}

/// Everything that defines a simulated landing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    /// The airframe (default: x500).
    pub vehicle: QuadrotorParams,
    /// The autopilot's inner-loop gains.
    pub autopilot: AutopilotGains,
    /// Camera and gear placement.
    pub mount: Mount,
    /// The carrier and its landing surface (default: static, 0.60 m).
    pub carrier: CarrierConfig,
    /// Wind (default: calm).
    pub wind: WindConfig,
    /// Initial state.
    pub initial: InitialState,
    /// Seed of every random process.
    pub seed: u64,
    /// Longest internal substep, s (<= 1 ms for the agreed fidelity; >= 10 us so that
    /// one `step` is bounded in work).
    pub max_substep_s: f64,
    /// Longest `step` accepted in one call, s (guards against absurd arguments).
    pub max_step_s: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            vehicle: QuadrotorParams::default(),
            autopilot: AutopilotGains::default(),
            mount: Mount::default(),
            carrier: CarrierConfig::default(),
            wind: WindConfig::default(),
            initial: InitialState::default(),
            seed: 0,
            max_substep_s: 0.001,
            max_step_s: 10.0,
        }
    }
}

fn check(field: &'static str, value: f64, ok: bool, why: &'static str) -> Result<(), SimError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(SimError::InvalidConfig { field, value, why })
    }
}

fn check_vec(field: &'static str, v: &Vector3<f64>, positive: bool) -> Result<(), SimError> {
    for &x in v.iter() {
        let why = if positive {
            "finite, > 0"
        } else {
            "finite, >= 0"
        };
        check(field, x, if positive { x > 0.0 } else { x >= 0.0 }, why)?;
    }
    Ok(())
}

impl WorldConfig {
    /// Check every value for its physical range (and the rotor layout for control).
    pub fn validate(&self) -> Result<(), SimError> {
        let v = &self.vehicle;
        check("vehicle.mass_kg", v.mass_kg, v.mass_kg > 0.0, "> 0")?;
        check_vec("vehicle.inertia_diag", &v.inertia_diag, true)?;
        for r in &v.rotors {
            check("vehicle.rotors.x_m", r.x_m, true, "finite")?;
            check("vehicle.rotors.y_m", r.y_m, true, "finite")?;
        }
        check("vehicle.rotor_z_m", v.rotor_z_m, true, "finite")?;
        check(
            "vehicle.motor_constant",
            v.motor_constant,
            v.motor_constant > 0.0,
            "> 0",
        )?;
        check(
            "vehicle.moment_constant",
            v.moment_constant,
            v.moment_constant > 0.0,
            "> 0",
        )?;
        check(
            "vehicle.max_rotor_speed",
            v.max_rotor_speed,
            v.max_rotor_speed > 0.0,
            "> 0",
        )?;
        check(
            "vehicle.time_constant_up_s",
            v.time_constant_up_s,
            v.time_constant_up_s > 0.0,
            "> 0",
        )?;
        check(
            "vehicle.time_constant_down_s",
            v.time_constant_down_s,
            v.time_constant_down_s > 0.0,
            "> 0",
        )?;
        check(
            "vehicle.rotor_drag_coefficient",
            v.rotor_drag_coefficient,
            v.rotor_drag_coefficient >= 0.0,
            ">= 0",
        )?;
        check(
            "vehicle.rotor_radius_m",
            v.rotor_radius_m,
            v.rotor_radius_m > 0.0,
            "> 0",
        )?;
        check(
            "vehicle.body_drag_area_m2",
            v.body_drag_area_m2,
            v.body_drag_area_m2 >= 0.0,
            ">= 0",
        )?;
        check(
            "vehicle.air_density",
            v.air_density,
            v.air_density >= 0.0,
            ">= 0",
        )?;
        check(
            "vehicle.ground_effect_max_gain",
            v.ground_effect_max_gain,
            v.ground_effect_max_gain >= 1.0,
            ">= 1",
        )?;
        check(
            "vehicle.liftoff_thrust_ratio",
            v.liftoff_thrust_ratio,
            v.liftoff_thrust_ratio >= 1.0,
            ">= 1",
        )?;
        Mixer::new(v).ok_or(SimError::DegenerateRotorLayout)?;
        let a = &self.autopilot;
        check_vec("autopilot.attitude_p", &a.attitude_p, false)?;
        check_vec("autopilot.rate_p", &a.rate_p, false)?;
        check_vec("autopilot.rate_i", &a.rate_i, false)?;
        check_vec("autopilot.rate_d", &a.rate_d, false)?;
        check_vec(
            "autopilot.rate_integrator_limit",
            &a.rate_integrator_limit,
            false,
        )?;
        check_vec("autopilot.max_rate", &a.max_rate, true)?;
        check_vec("autopilot.torque_scale_nm", &a.torque_scale_nm, true)?;
        check(
            "autopilot.derivative_cutoff_hz",
            a.derivative_cutoff_hz,
            a.derivative_cutoff_hz > 0.0,
            "> 0",
        )?;
        check(
            "autopilot.setpoint_timeout_s",
            a.setpoint_timeout_s,
            a.setpoint_timeout_s > 0.0,
            "> 0",
        )?;
        check(
            "autopilot.failsafe_descent_mps",
            a.failsafe_descent_mps,
            a.failsafe_descent_mps >= 0.0,
            ">= 0",
        )?;
        check(
            "autopilot.failsafe_speed_gain",
            a.failsafe_speed_gain,
            a.failsafe_speed_gain >= 0.0,
            ">= 0",
        )?;
        let m = &self.mount;
        for &x in m.t_bc_m.iter() {
            check("mount.t_bc_m", x, true, "finite")?;
        }
        check(
            "mount.gear_z_m",
            m.gear_z_m,
            m.gear_z_m < v.rotor_z_m,
            "finite, below the rotors",
        )?;
        check(
            "mount.foot_half_spacing_m",
            m.foot_half_spacing_m,
            m.foot_half_spacing_m > 0.0,
            "> 0",
        )?;
        let c = &self.carrier;
        for &x in c.origin_world_m.iter() {
            check("carrier.origin_world_m", x, true, "finite")?;
        }
        check("carrier.heading_rad", c.heading_rad, true, "finite")?;
        check("carrier.speed_mps", c.speed_mps, c.speed_mps >= 0.0, ">= 0")?;
        check("carrier.travel_m", c.travel_m, c.travel_m >= 0.0, ">= 0")?;
        if let Some(acc) = c.accel_mps2 {
            check("carrier.accel_mps2", acc, acc > 0.0, "> 0")?;
        }
        check(
            "carrier.surface_height_m",
            c.surface_height_m,
            c.surface_height_m > c.floor_z_m,
            "above the floor",
        )?;
        check("carrier.floor_z_m", c.floor_z_m, true, "finite")?;
        for &x in c.surface_centre_m.iter() {
            check("carrier.surface_centre_m", x, true, "finite")?;
        }
        for &x in c.surface_size_m.iter() {
            check("carrier.surface_size_m", x, x >= 0.0, ">= 0")?;
        }
        let w = &self.wind;
        for &x in w.mean_world_mps.iter() {
            check("wind.mean_world_mps", x, true, "finite")?;
        }
        check(
            "wind.gust_sigma_mps",
            w.gust_sigma_mps,
            w.gust_sigma_mps >= 0.0,
            ">= 0",
        )?;
        check(
            "wind.vertical_gust_sigma_mps",
            w.vertical_gust_sigma_mps,
            w.vertical_gust_sigma_mps >= 0.0,
            ">= 0",
        )?;
        check(
            "wind.gust_time_constant_s",
            w.gust_time_constant_s,
            w.gust_time_constant_s > 0.0,
            "> 0",
        )?;
        let i = &self.initial;
        for &x in i
            .camera_in_target_m
            .iter()
            .chain(i.velocity_world_mps.iter())
        {
            check("initial", x, true, "finite")?;
        }
        check("initial.heading_rad", i.heading_rad, true, "finite")?;
        check(
            "max_substep_s",
            self.max_substep_s,
            (1e-5..=0.01).contains(&self.max_substep_s),
            "in [1e-5, 0.01]",
        )?;
        check(
            "max_step_s",
            self.max_step_s,
            self.max_step_s > 0.0 && self.max_step_s <= 3600.0,
            "in (0, 3600]",
        )?;
        Ok(())
    }
}
