//! Roll and pitch from the moire phase at the principal point (eqs. 2.21-2.22).
//!
//! Derivation. Let P be the target point on the optical axis (the principal point's
//! preimage, found from the dots), s_p its coordinate along a strip's axis. The thesis
//! carries the unwrapped start phase to P along the strip (eq. 2.22, phase grows by 2 pi
//! per on-target period k L h / d), `Phi_p = Phi_0 + 2 pi (s_p - s_0) d / (k L h)`, and
//! reads the axis' angle from the vertical off it (eq. 2.21), `tan(theta) = k L (Phi_p -
//! psi) / (2 pi d)`. With eq. 2.16, `Phi_0 - psi = 2 pi d (s_0 - c_s) / (k L h)`, so
//! `tan(theta) = (s_p - c_s) / h`: the slope of the optical axis is the horizontal
//! offset, camera to P, over the height. That is the geometry the phase encodes, and it
//! stays exact at any tilt once c_s comes from the exact eq. 2.16 (see
//! [`crate::fringe::model`]). Rotation and translation, coupled to first order in the
//! image (Appendix A), are thus separated: c from the moire, P from the image.
//!
//! The optical axis in T is `v = (P_x - c_x, P_y - c_y, -h)`. In the yawed level frame
//! (`v_Y = Rz(-yaw) R_LT v`), `R_YC e_z = Ry(roll) Rx(pitch) e_z = (cos(pitch)
//! sin(roll), -sin(pitch), cos(pitch) cos(roll))`, which gives roll and pitch.

use crate::pose::level_rotation;
use nalgebra::{Rotation3, Vector2, Vector3};

/// (roll, pitch) of a camera at `camera` whose optical axis meets the top layer at
/// `axis_point`, with heading `yaw`. `None` when the axis does not point down.
pub fn roll_pitch(
    camera: &Vector3<f64>,
    axis_point: &Vector2<f64>,
    yaw: f64,
) -> Option<(f64, f64)> {
    let v = Vector3::new(axis_point.x - camera.x, axis_point.y - camera.y, -camera.z);
    let v_l = level_rotation().inverse() * v;
    let v_y = Rotation3::from_euler_angles(0.0, 0.0, -yaw) * v_l;
    if v_y.z.is_nan() || v_y.z <= 0.0 {
        return None;
    }
    let roll = v_y.x.atan2(v_y.z);
    let pitch = (-v_y.y).atan2(v_y.x.hypot(v_y.z));
    Some((roll, pitch))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;

    #[test]
    fn inverts_the_conventions_rotation() {
        for (r, p, y) in [
            (0.0, 0.0, 0.0),
            (0.1, -0.2, 0.5),
            (-0.5, 0.45, -2.5),
            (0.3, 0.3, 3.0),
        ] {
            let c = Vector3::new(0.1, 0.2, 0.6);
            let pose = Pose::from_rpy(c, r, p, y);
            let axis = pose.camera_to_target_dir(&Vector3::new(0.0, 0.0, 1.0));
            let hit = c + axis * (-c.z / axis.z);
            let (r2, p2) = roll_pitch(&c, &hit.xy(), y).unwrap();
            assert!(
                (r2 - r).abs() < 1e-12 && (p2 - p).abs() < 1e-12,
                "{r2} {p2} vs {r} {p}"
            );
        }
    }
}
