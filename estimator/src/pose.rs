//! Camera pose in the target frame, and the roll/pitch/yaw of CONVENTIONS.md.
//!
//! R_TC = R_TL * Rz(yaw) * Ry(roll) * Rx(pitch), R_TL = diag(1, -1, -1): roll turns the
//! optical axis towards +X (coupled with X), pitch about the camera x axis (coupled
//! with Y), yaw about the optical axis.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The camera's pose in the target frame T: optical centre and camera-to-target rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Optical centre in T, metres.
    pub position: Vector3<f64>,
    /// R_TC: camera vectors into T.
    pub rotation: UnitQuaternion<f64>,
}

/// R_TL: the level camera (looking straight down, x along +X).
pub fn level_rotation() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0))
}

impl Pose {
    pub fn new(position: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Pose {
        Pose { position, rotation }
    }

    /// From position and the conventions' roll, pitch, yaw (radians).
    pub fn from_rpy(position: Vector3<f64>, roll: f64, pitch: f64, yaw: f64) -> Pose {
        // nalgebra's from_euler_angles(a, b, c) = Rz(c) * Ry(b) * Rx(a).
        let m = Rotation3::from_euler_angles(pitch, roll, yaw);
        let r = level_rotation() * m;
        Pose::new(position, UnitQuaternion::from_rotation_matrix(&r))
    }

    /// From a quaternion given as (w, x, y, z); normalised.
    pub fn from_wxyz(position: Vector3<f64>, w: f64, x: f64, y: f64, z: f64) -> Pose {
        let q = nalgebra::Quaternion::new(w, x, y, z);
        Pose::new(position, UnitQuaternion::from_quaternion(q))
    }

    /// (roll, pitch, yaw) in radians.
    pub fn rpy(&self) -> (f64, f64, f64) {
        let m = level_rotation().inverse() * self.rotation.to_rotation_matrix();
        let (pitch, roll, yaw) = m.euler_angles();
        (roll, pitch, yaw)
    }

    /// Quaternion (w, x, y, z) with w >= 0, as the files write it.
    pub fn wxyz(&self) -> [f64; 4] {
        let q = self.rotation.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        [s * q.w, s * q.i, s * q.j, s * q.k]
    }

    /// A target-frame point in camera coordinates.
    pub fn target_to_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(&(p - self.position))
    }

    /// A camera-frame vector in target coordinates.
    pub fn camera_to_target_dir(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transform_vector(v)
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|v| v.is_finite())
            && self.rotation.coords.iter().all(|v| v.is_finite())
    }

    /// Angle between two rotations, radians.
    pub fn angle_to(&self, other: &Pose) -> f64 {
        self.rotation.angle_to(&other.rotation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_worked_examples() {
        let p = Vector3::new(0.1075, 0.1397, 0.6);
        let cases = [
            ((0.0, 0.0, 0.0), [0.0, 1.0, 0.0, 0.0]),
            ((0.1, 0.0, 0.0), [0.0, 0.99875, 0.0, 0.049979]),
            ((0.0, 0.1, 0.0), [0.049979, -0.99875, 0.0, 0.0]),
            ((0.0, 0.0, 0.1), [0.0, 0.99875, -0.049979, 0.0]),
        ];
        for ((r, pi, y), q) in cases {
            let pose = Pose::from_rpy(p, r, pi, y);
            let got = pose.wxyz();
            // A quaternion and its negative are the same rotation; compare up to sign.
            let dot: f64 = got.iter().zip(q.iter()).map(|(a, b)| a * b).sum();
            assert!(
                (dot.abs() - 1.0).abs() < 1e-5,
                "rpy {r} {pi} {y}: {got:?} vs {q:?}"
            );
            let (r2, p2, y2) = pose.rpy();
            assert!((r2 - r).abs() < 1e-12 && (p2 - pi).abs() < 1e-12 && (y2 - y).abs() < 1e-12);
        }
    }

    #[test]
    fn level_camera_looks_down() {
        let pose = Pose::from_rpy(Vector3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
        let origin = pose.target_to_camera(&Vector3::zeros());
        assert!((origin - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        // +X in the target is +x (right) in the image, +Y is up (-y).
        let x = pose.target_to_camera(&Vector3::new(0.1, 0.0, 0.0));
        let y = pose.target_to_camera(&Vector3::new(0.0, 0.1, 0.0));
        assert!(x.x > 0.0 && y.y < 0.0);
    }
}
