//! The airframe: PX4's x500 as published in PX4-gazebo-models, and how the camera and
//! landing gear sit on it.
//!
//! Figures, with their source (PX4/PX4-gazebo-models, commit 5577035, files
//! `models/x500_base/model.sdf` and `models/x500/model.sdf`):
//! - mass 2.0 kg, inertia diag(0.021667, 0.021667, 0.040) kg m^2 (`base_link` inertial);
//! - rotors at (+-0.174, +-0.174) m, 0.06 m above the base link (rotor link poses);
//!   rotor 0 front-right and 1 rear-left turn counter-clockwise, 2 front-left and 3
//!   rear-right clockwise (`turningDirection`), PX4's quad-X numbering;
//! - motor constant 8.54858e-06 N/(rad/s)^2, moment constant 0.016 m, max rotor speed
//!   1000 rad/s, time constants 0.0125 s up and 0.025 s down, rotor drag coefficient
//!   8.06428e-05 N s/m per rad/s (`MulticopterMotorModel` plugin);
//! - rotor radius 0.1396 m: half the propeller collision box length 0.2792 m. The brief
//!   suggested ~0.127 m (10"); the model's props (mesh `1345_prop`, 13 x 4.5") are larger,
//!   so the model's own box is taken.
//!
//! Not in the model, estimated here: body drag area Cd*A = 0.05 m^2 (a 0.35 m square
//! centre plate with arms, Cd ~ 1 over ~0.05 m^2 frontal area), air density 1.225 kg/m^3
//! (ISA sea level), and the ground-effect clamp (Cheeseman-Bennett is only fitted for
//! z/R > 0.5, where the gain is 4/3; closer the gain is held at 4/3). The rolling moment
//! (1e-06) is left out: it is three orders below the yaw moment.
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Which way a rotor turns, seen from above; it sets the sign of its reaction torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Spin {
    /// Counter-clockwise seen from above: its drag torque yaws the body clockwise (-z).
    Ccw,
    /// Clockwise seen from above: its drag torque yaws the body counter-clockwise (+z).
    Cw,
}

impl Spin {
    /// Sign of the reaction torque about +z_B per unit thrust.
    pub fn yaw_sign(self) -> f64 {
        match self {
            Spin::Ccw => -1.0,
            Spin::Cw => 1.0,
        }
    }
}

/// One rotor's place on the frame (body FLU, metres) and its direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rotor {
    /// Forward offset of the hub from the CoG.
    pub x_m: f64,
    /// Leftward offset of the hub from the CoG.
    pub y_m: f64,
    /// Turning direction.
    pub spin: Spin,
}

/// The quadrotor's physical figures (default: PX4 x500, see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuadrotorParams {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Principal moments of inertia about the body axes, kg m^2.
    pub inertia_diag: Vector3<f64>,
    /// The four rotors, in PX4 motor order.
    pub rotors: [Rotor; 4],
    /// Height of the rotor discs above the CoG (body z), m; for ground effect.
    pub rotor_z_m: f64,
    /// Thrust per squared rotor speed, N/(rad/s)^2.
    pub motor_constant: f64,
    /// Reaction torque per thrust, m.
    pub moment_constant: f64,
    /// Highest rotor speed, rad/s.
    pub max_rotor_speed: f64,
    /// First-order lag when speeding up, s.
    pub time_constant_up_s: f64,
    /// First-order lag when slowing down, s (slower: the motor only brakes by drag).
    pub time_constant_down_s: f64,
    /// Rotor (blade flapping / induced) drag: force per rotor speed per air speed in the
    /// disc plane, N s/m per rad/s.
    pub rotor_drag_coefficient: f64,
    /// Propeller radius, m (ground effect).
    pub rotor_radius_m: f64,
    /// Body drag area Cd*A, m^2 (quadratic drag on the air-relative velocity).
    pub body_drag_area_m2: f64,
    /// Air density, kg/m^3.
    pub air_density: f64,
    /// Whether ground effect is modelled.
    pub ground_effect: bool,
    /// Largest ground-effect thrust gain (the Cheeseman-Bennett value at z = R/2).
    pub ground_effect_max_gain: f64,
    /// Thrust over weight needed to leave the ground once resting (hysteresis, so that
    /// ground effect alone does not make the vehicle hop).
    pub liftoff_thrust_ratio: f64,
}

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.80665;

impl Default for QuadrotorParams {
    fn default() -> Self {
        let a = 0.174;
        Self {
            mass_kg: 2.0,
            inertia_diag: Vector3::new(0.021_666_666_666_666_67, 0.021_666_666_666_666_67, 0.04),
            rotors: [
                Rotor {
                    x_m: a,
                    y_m: -a,
                    spin: Spin::Ccw,
                },
                Rotor {
                    x_m: -a,
                    y_m: a,
                    spin: Spin::Ccw,
                },
                Rotor {
                    x_m: a,
                    y_m: a,
                    spin: Spin::Cw,
                },
                Rotor {
                    x_m: -a,
                    y_m: -a,
                    spin: Spin::Cw,
                },
            ],
            rotor_z_m: 0.06,
            motor_constant: 8.54858e-06,
            moment_constant: 0.016,
            max_rotor_speed: 1000.0,
            time_constant_up_s: 0.0125,
            time_constant_down_s: 0.025,
            rotor_drag_coefficient: 8.06428e-05,
            rotor_radius_m: 0.1396,
            body_drag_area_m2: 0.05,
            air_density: 1.225,
            ground_effect: true,
            ground_effect_max_gain: 4.0 / 3.0,
            liftoff_thrust_ratio: 1.05,
        }
    }
}

impl QuadrotorParams {
    /// Weight, N.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * GRAVITY
    }
    /// Largest thrust of one rotor, N.
    pub fn max_rotor_thrust_n(&self) -> f64 {
        self.motor_constant * self.max_rotor_speed * self.max_rotor_speed
    }
    /// Rotor speed at which four rotors carry the weight out of ground effect, rad/s.
    pub fn hover_rotor_speed(&self) -> f64 {
        (self.weight_n() / (4.0 * self.motor_constant)).sqrt()
    }
    /// Hub position in the body frame (FLU), m.
    pub fn rotor_position(&self, i: usize) -> Vector3<f64> {
        let r = &self.rotors[i];
        Vector3::new(r.x_m, r.y_m, self.rotor_z_m)
    }
}

/// Where the camera and the feet are on the body. The camera's rotation is fixed by the
/// agreement with the controller: R_BC = diag(1, -1, -1) (looking down, image x forward).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mount {
    /// Camera optical centre in B, m.
    pub t_bc_m: Vector3<f64>,
    /// Body z of the feet's bottoms, m (negative: below the CoG).
    pub gear_z_m: f64,
    /// Feet at (+-d, +-d) in body x, y, m.
    pub foot_half_spacing_m: f64,
}

impl Default for Mount {
    fn default() -> Self {
        let t_bc = Vector3::new(0.0, 0.0, -0.05);
        Self {
            t_bc_m: t_bc,
            // The camera sits 0.10 m above the bottom of the gear.
            gear_z_m: t_bc.z - 0.10,
            foot_half_spacing_m: 0.15,
        }
    }
}

impl Mount {
    /// The four feet in B, m.
    pub fn feet(&self) -> [Vector3<f64>; 4] {
        let d = self.foot_half_spacing_m;
        let z = self.gear_z_m;
        [
            Vector3::new(d, d, z),
            Vector3::new(d, -d, z),
            Vector3::new(-d, d, z),
            Vector3::new(-d, -d, z),
        ]
    }
}
