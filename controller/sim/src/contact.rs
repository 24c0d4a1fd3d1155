//! Landing-gear contact: when a foot first reaches the landing surface (coming down
//! onto it from above, within its extent) or the floor, record the touchdown; then hold
//! the vehicle at rest on what it touched until its thrust lifts it off. No bouncing:
//! the closed-loop tests judge the touchdown state, not the dynamics of the gear.
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// The first contact of the gear with anything.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touchdown {
    /// Simulated time of contact, s.
    pub t_s: f64,
    /// The camera's pose in T at contact (p_TC, R_TC).
    pub camera_in_target: Isometry3<f64>,
    /// True when the gear met the landing surface, false when it met the floor.
    pub on_surface: bool,
    /// Speed of the touching foot towards what it touched, m/s (positive: descending).
    pub vertical_speed: f64,
    /// Horizontal speed of the touching foot relative to what it touched, m/s.
    pub horizontal_speed_rel_surface: f64,
}

/// What the resting vehicle sits on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rest {
    /// On the carrier's surface: the body's pose in T is fixed (it rides along).
    Surface {
        /// R_TB while resting (level, the heading it landed with).
        attitude_t: UnitQuaternion<f64>,
        /// p_TB while resting, m.
        position_t: Vector3<f64>,
    },
    /// On the floor: the body's pose in W is fixed.
    Floor {
        /// R_WB while resting.
        attitude_w: UnitQuaternion<f64>,
        /// p_WB while resting, m.
        position_w: Vector3<f64>,
    },
}

/// The heading-only part of an attitude: rotation about z by the body x axis' azimuth.
pub fn level_with_heading(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let x = q * Vector3::x();
    let yaw = if x.x.hypot(x.y) > 1e-9 {
        x.y.atan2(x.x)
    } else {
        0.0
    };
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
}
