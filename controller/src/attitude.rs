//! Desired acceleration to (attitude, collective thrust), the form PX4 and ArduPilot
//! take in SET_ATTITUDE_TARGET. A multirotor can only push along its body z axis, so
//! the acceleration fixes the thrust vector f = m (a + g z_T) and the heading fixes
//! the rotation about it. Limits are applied with vertical priority: height is held
//! first, the horizontal demand is shortened (direction kept) to fit the tilt and
//! thrust limits, because losing height near the ground is the worse failure.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// What the airframe can do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustLimits {
    pub mass_kg: f64,
    pub gravity: f64,
    pub tilt_max_rad: f64,
    pub thrust_min_n: f64,
    pub thrust_max_n: f64,
}

/// The command for one acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeThrust {
    /// R_TB, body FLU into T.
    pub attitude: UnitQuaternion<f64>,
    pub thrust_n: f64,
    /// The acceleration this command produces, thrust * R_TB z / m - g: equal to the
    /// demand unless a limit was hit.
    pub achieved: Vector3<f64>,
    /// A limit shortened the demand.
    pub saturated: bool,
}

/// R_TB for a thrust axis `z_b` (unit, in T, upward) and body heading `heading` (rad,
/// body x projected on T's XY plane at this angle from X).
pub fn attitude_from_axis(z_b: &Vector3<f64>, heading: f64) -> UnitQuaternion<f64> {
    let x_c = Vector3::new(heading.cos(), heading.sin(), 0.0);
    // z_b is never horizontal (tilt limit < 90 deg), so the cross product is not zero.
    let y_b = z_b.cross(&x_c).normalize();
    let x_b = y_b.cross(z_b);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_b, y_b, *z_b]));
    let q = UnitQuaternion::from_rotation_matrix(&r);
    if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    }
}

/// Attitude and thrust producing `accel` (T axes, m/s^2) within `limits`. A
/// non-finite demand is treated as zero acceleration (hover).
pub fn attitude_from_acceleration(
    accel: &Vector3<f64>,
    heading: f64,
    limits: &ThrustLimits,
) -> AttitudeThrust {
    let accel = if accel.iter().all(|v| v.is_finite()) {
        *accel
    } else {
        Vector3::zeros()
    };
    let heading = if heading.is_finite() { heading } else { 0.0 };
    let m = limits.mass_kg;
    let wanted = m * (accel + Vector3::z() * limits.gravity);
    // Vertical first: at least the minimum thrust, never more than the maximum.
    let fz = wanted
        .z
        .clamp(limits.thrust_min_n.max(1e-3), limits.thrust_max_n);
    // Horizontal: within the tilt cone and within the thrust left over.
    let fxy_wanted = Vector3::new(wanted.x, wanted.y, 0.0);
    let room = (limits.thrust_max_n.powi(2) - fz * fz).max(0.0).sqrt();
    let fxy_max = (fz * limits.tilt_max_rad.tan()).min(room);
    let n = fxy_wanted.norm();
    let fxy = if n > fxy_max {
        fxy_wanted * (fxy_max / n)
    } else {
        fxy_wanted
    };
    let f = Vector3::new(fxy.x, fxy.y, fz);
    let thrust = f.norm();
    let z_b = f / thrust;
    let achieved = f / m - Vector3::z() * limits.gravity;
    AttitudeThrust {
        attitude: attitude_from_axis(&z_b, heading),
        thrust_n: thrust,
        achieved,
        saturated: (f - wanted).norm() > 1e-9 * (1.0 + wanted.norm()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ThrustLimits {
        ThrustLimits {
            mass_kg: 2.0,
            gravity: 9.81,
            tilt_max_rad: 20f64.to_radians(),
            thrust_min_n: 2.0,
            thrust_max_n: 40.0,
        }
    }

    /// Physical invariant: the vehicle's acceleration under the command,
    /// thrust * R_TB e_z / m - g, is the demand when no limit is hit.
    #[test]
    fn demanded_acceleration_is_reproduced_exactly() {
        let l = limits();
        for (a, heading) in [
            (Vector3::new(0.0, 0.0, 0.0), 0.0),
            (Vector3::new(1.0, -0.5, 0.3), 0.7),
            (Vector3::new(-2.0, 1.5, -1.0), -2.5),
            (Vector3::new(0.3, 0.2, 5.0), 3.0),
        ] {
            let c = attitude_from_acceleration(&a, heading, &l);
            assert!(!c.saturated);
            let produced =
                c.thrust_n * (c.attitude * Vector3::z()) / l.mass_kg - Vector3::z() * l.gravity;
            assert!((produced - a).norm() < 1e-12, "{a} -> {produced}");
            // Heading: body x lies in the vertical plane of the heading direction
            // (body y is perpendicular to it) and points forward along it.
            let x_c = Vector3::new(heading.cos(), heading.sin(), 0.0);
            assert!((c.attitude * Vector3::y()).dot(&x_c).abs() < 1e-12);
            assert!((c.attitude * Vector3::x()).dot(&x_c) > 0.9);
        }
    }

    /// Hover, heading 0: R_TB is the identity and thrust is m g (the agreed
    /// convention: level, heading 0 <=> R_TC = diag(1,-1,-1) with R_BC = diag(1,-1,-1)).
    #[test]
    fn hover_is_level_at_weight() {
        let l = limits();
        let c = attitude_from_acceleration(&Vector3::zeros(), 0.0, &l);
        assert!(c.attitude.angle() < 1e-12);
        assert!((c.thrust_n - 2.0 * 9.81).abs() < 1e-12);
    }

    #[test]
    fn tilt_and_thrust_limits_hold_and_keep_direction() {
        let l = limits();
        let a = Vector3::new(30.0, 40.0, 0.0);
        let c = attitude_from_acceleration(&a, 0.0, &l);
        assert!(c.saturated);
        let z = c.attitude * Vector3::z();
        assert!(z.z.acos() <= l.tilt_max_rad + 1e-12);
        // Height kept (vertical priority), direction of the horizontal push kept.
        assert!(c.achieved.z.abs() < 1e-12);
        assert!((c.achieved.y / c.achieved.x - 4.0 / 3.0).abs() < 1e-12);
        let down = attitude_from_acceleration(&Vector3::new(0.0, 0.0, -50.0), 0.0, &l);
        assert!((down.thrust_n - l.thrust_min_n).abs() < 1e-12);
        let up = attitude_from_acceleration(&Vector3::new(5.0, 0.0, 50.0), 0.0, &l);
        assert!(up.thrust_n <= l.thrust_max_n + 1e-9);
    }
}
