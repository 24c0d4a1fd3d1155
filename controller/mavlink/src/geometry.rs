//! The frame algebra between the estimator's world (camera C in target T) and the
//! autopilot's (body FRD in its local NED, or in our vision frame V).
//!
//! Frames:
//! - T: target frame (CONVENTIONS.md), Z up.
//! - C: camera, OpenCV axes. Mounted so that camera x = body forward, y = right,
//!   z = down: R_{FRD,C} = identity; camera centre at `t_bc` in FRD.
//! - B: vehicle body, FRD (the aerospace and MAVLink convention).
//! - V: the vision frame sent in VISION_POSITION_ESTIMATE / ODOMETRY, a NED-like frame
//!   fixed to the target: x = X_T, y = -Y_T, z = -Z_T. Its "north" is the target's X,
//!   not geographic north, so the autopilot must not fuse its yaw as a compass
//!   heading (PX4: ODOMETRY frame MAV_FRAME_LOCAL_FRD; ArduPilot: do not select
//!   ExternalNav as the yaw source unless the target is aligned).
//! - N: the autopilot's local NED (LOCAL_POSITION_NED, ATTITUDE).
//!
//! Isometries are named `x_ab`: the pose of frame b in frame a (maps b coordinates to a).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::estimate::Estimate;

/// R_VT = diag(1, -1, -1): T to the vision frame. It equals R_TL of CONVENTIONS.md (and is its own inverse).
pub fn r_vt() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
    )))
}

/// The body (FRD) pose in T from the camera pose: R_TB = R_TC R_BC^T with R_BC =
/// identity, p_TB = p_TC - R_TB t_BC.
pub fn body_in_target(est: &Estimate, t_bc: &Vector3<f64>) -> Isometry3<f64> {
    let r_tb = est.q_tc();
    let p_tb = est.p_tc() - r_tb * t_bc;
    Isometry3::from_parts(Translation3::from(p_tb), r_tb)
}

/// The landing point as seen from the camera, in C: R_TC^T (p_land - p_TC).
pub fn target_in_camera(est: &Estimate, landing_t: &Vector3<f64>) -> Vector3<f64> {
    est.q_tc().inverse() * (landing_t - est.p_tc())
}

/// The landing point relative to the body origin, in FRD: R_BC v_C + t_BC.
pub fn target_in_body(
    est: &Estimate,
    landing_t: &Vector3<f64>,
    t_bc: &Vector3<f64>,
) -> Vector3<f64> {
    target_in_camera(est, landing_t) + t_bc
}

/// LANDING_TARGET angle_x, angle_y: the angular offsets of the target from the image
/// centre, about the image axes (x right = body forward, y down = body right), rad.
pub fn image_angles(v_c: &Vector3<f64>) -> (f64, f64) {
    (v_c.x.atan2(v_c.z), v_c.y.atan2(v_c.z))
}

/// Angular size (rad) of an object `size` m across at `distance` m.
pub fn angular_size(size: f64, distance: f64) -> f64 {
    2.0 * (0.5 * size).atan2(distance)
}

/// The body pose in the vision frame V.
pub fn body_in_vision(x_tb: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::identity(), r_vt()) * x_tb
}

/// R_NB from ATTITUDE's roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll).
pub fn ned_from_frd(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// The target frame in the autopilot's local NED, through the current relative pose:
/// X_NT = X_NB X_TB^-1.
pub fn target_in_ned(x_nb: &Isometry3<f64>, x_tb: &Isometry3<f64>) -> Isometry3<f64> {
    x_nb * x_tb.inverse()
}

/// The estimator's sigmas [x, y, z, roll_c, pitch_c, yaw_c] as sigmas of the vision
/// pose [x, y, z, roll, pitch, yaw] (aerospace ZYX angles of R_VB).
///
/// Position: V only flips the signs of y and z, so variances are unchanged. Angles:
/// R_VB = R_VT R_TC = R_TL^T R_TL Rz(yaw_c) Ry(roll_c) Rx(pitch_c), which is exactly the
/// aerospace Rz(yaw) Ry(pitch) Rx(roll) with yaw = yaw_c, pitch = roll_c,
/// roll = pitch_c (camera x = forward, y = right), so the mapping is exact, not small-angle.
pub fn vision_sigmas(sigma: &[f64; 6]) -> [f64; 6] {
    [sigma[0], sigma[1], sigma[2], sigma[4], sigma[3], sigma[5]]
}

/// The 21-entry row-major upper triangle of a diagonal 6x6 covariance (MAVLink's layout).
pub fn diagonal_covariance(sigma: &[f64; 6]) -> [f32; 21] {
    let mut cov = [0.0f32; 21];
    let mut index = 0;
    for (row, s) in sigma.iter().enumerate() {
        cov[index] = (s * s) as f32;
        index += 6 - row;
    }
    cov
}

/// A quaternion as MAVLink's (w, x, y, z) with w >= 0.
pub fn wxyz(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let q = q.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [
        (s * q.w) as f32,
        (s * q.i) as f32,
        (s * q.j) as f32,
        (s * q.k) as f32,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rx(a: f64) -> Matrix3<f64> {
        Matrix3::new(1.0, 0.0, 0.0, 0.0, a.cos(), -a.sin(), 0.0, a.sin(), a.cos())
    }
    fn ry(a: f64) -> Matrix3<f64> {
        Matrix3::new(a.cos(), 0.0, a.sin(), 0.0, 1.0, 0.0, -a.sin(), 0.0, a.cos())
    }
    fn rz(a: f64) -> Matrix3<f64> {
        Matrix3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0)
    }
    fn r_tl() -> Matrix3<f64> {
        Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
    }

    /// An estimate from CONVENTIONS roll, pitch, yaw, built with explicit matrices.
    fn estimate(p: [f64; 3], roll: f64, pitch: f64, yaw: f64) -> Estimate {
        let r = r_tl() * rz(yaw) * ry(roll) * rx(pitch);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let q = q.quaternion();
        Estimate::new(0, p, [q.w, q.i, q.j, q.k], [0.0; 6]).unwrap()
    }

    #[test]
    fn level_camera_above_point_sees_it_straight_down() {
        // Level camera 0.6 m above the landing point: the point is 0.6 m along body
        // down from the camera, plus the 5 cm mount offset.
        let land = Vector3::new(0.1575, 0.0597, 0.0);
        let est = estimate([0.1575, 0.0597, 0.6], 0.0, 0.0, 0.0);
        let v = target_in_body(&est, &land, &Vector3::new(0.0, 0.0, 0.05));
        assert!((v - Vector3::new(0.0, 0.0, 0.65)).norm() < 1e-12, "{v}");
        let (ax, ay) = image_angles(&target_in_camera(&est, &land));
        assert!(ax.abs() < 1e-12 && ay.abs() < 1e-12);
    }

    #[test]
    fn level_camera_offset_in_x_sees_target_forward() {
        // Camera level, yaw 0: camera x = T's X = body forward. The point 0.2 m further
        // along +X is 0.2 m forward, at angle_x = atan(0.2 / 0.5).
        let est = estimate([0.0, 0.0, 0.5], 0.0, 0.0, 0.0);
        let land = Vector3::new(0.2, 0.0, 0.0);
        let v_c = target_in_camera(&est, &land);
        assert!((v_c - Vector3::new(0.2, 0.0, 0.5)).norm() < 1e-12);
        let (ax, _) = image_angles(&v_c);
        assert!((ax - (0.2f64 / 0.5).atan()).abs() < 1e-12);
        // +Y of T is body left (-right) when level with yaw 0.
        let v = target_in_camera(&est, &Vector3::new(0.0, 0.3, 0.0));
        assert!((v - Vector3::new(0.0, -0.3, 0.5)).norm() < 1e-12);
    }

    #[test]
    fn target_distance_is_frame_invariant() {
        // The body-to-point distance equals the distance computed in T from the body position.
        let est = estimate([0.3, -0.1, 0.8], 0.07, -0.05, 1.2);
        let t_bc = Vector3::new(0.02, -0.01, 0.05);
        let land = Vector3::new(0.1575, 0.0597, 0.0);
        let v = target_in_body(&est, &land, &t_bc);
        let x_tb = body_in_target(&est, &t_bc);
        let in_t = land - x_tb.translation.vector;
        assert!((v.norm() - in_t.norm()).abs() < 1e-12);
        // and the body vector maps back to the point through the body pose
        assert!((x_tb * nalgebra::Point3::from(v) - nalgebra::Point3::from(land)).norm() < 1e-12);
    }

    #[test]
    fn vision_angles_are_the_conventions_angles_swapped() {
        let (roll_c, pitch_c, yaw_c) = (0.1, -0.2, 0.7);
        let est = estimate([0.0, 0.0, 0.5], roll_c, pitch_c, yaw_c);
        let x_vb = body_in_vision(&body_in_target(&est, &Vector3::zeros()));
        let (roll, pitch, yaw) = x_vb.rotation.euler_angles();
        assert!((roll - pitch_c).abs() < 1e-12);
        assert!((pitch - roll_c).abs() < 1e-12);
        assert!((yaw - yaw_c).abs() < 1e-12);
        // position: x = X, y = -Y, z = -Z
        let est = estimate([0.1, 0.2, 0.5], 0.0, 0.0, 0.0);
        let x_vb = body_in_vision(&body_in_target(&est, &Vector3::zeros()));
        assert!((x_vb.translation.vector - Vector3::new(0.1, -0.2, -0.5)).norm() < 1e-12);
    }

    #[test]
    fn ned_from_frd_is_zyx() {
        let (r, p, y) = (0.1, 0.2, -0.3);
        let want = rz(y) * ry(p) * rx(r);
        let got = ned_from_frd(r, p, y).to_rotation_matrix().into_inner();
        assert!((want - got).norm() < 1e-12);
    }

    #[test]
    fn covariance_layout_puts_variances_on_the_diagonal() {
        let cov = diagonal_covariance(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // Upper triangle, row-major: (0,0)=0, (1,1)=6, (2,2)=11, (3,3)=15, (4,4)=18, (5,5)=20.
        let expect = [
            (0, 1.0),
            (6, 4.0),
            (11, 9.0),
            (15, 16.0),
            (18, 25.0),
            (20, 36.0),
        ];
        for (i, v) in expect {
            assert_eq!(cov[i], v);
        }
        assert_eq!(cov.iter().filter(|c| **c != 0.0).count(), 6);
    }

    #[test]
    fn wxyz_has_nonnegative_w() {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(-0.5, 0.5, 0.5, 0.5));
        assert_eq!(wxyz(&q), [0.5, -0.5, -0.5, -0.5]);
    }
}
