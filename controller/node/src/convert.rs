//! Between the shared-memory messages and the libraries' types: poses and references
//! into controller measurements, commands out, commands into the simulator's
//! attitude target, simulator poses into reference messages.

use controller::{Command, Measurement, Mode, Source};
use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3};
use shm_config::{ControlCommand, ControlMode, PoseMsg, ReferencePose, CMD_STATE_VALID};
use vehicle_sim::AttitudeTarget;

/// A unit quaternion from (w, x, y, z), `None` when it is not finite or far from unit
/// (a corrupt message must not become a rotation).
pub fn unit_quaternion(wxyz: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let [w, x, y, z] = wxyz;
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    (n.is_finite() && (0.5..1.5).contains(&n)).then(|| UnitQuaternion::from_quaternion(q))
}

fn vector(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// A valid estimator pose as a vision measurement; `None` for a refused frame or a
/// pose whose numbers are not usable.
pub fn vision(p: &PoseMsg) -> Option<Measurement> {
    if !p.is_valid() {
        return None;
    }
    Some(Measurement {
        capture_ns: p.capture_ns,
        position: vector(p.position),
        rotation: unit_quaternion(p.quaternion_wxyz)?,
        sigma: (p.has_sigma != 0).then_some(p.sigma),
        source: Source::Vision,
    })
}

/// A reference pose (bridge, truth) as a reference measurement; position-only
/// references (GPS without attitude) are not used by the controller.
pub fn reference(r: &ReferencePose) -> Option<Measurement> {
    if !r.has_attitude() {
        return None;
    }
    Some(Measurement {
        capture_ns: r.t_ns,
        position: vector(r.position),
        rotation: unit_quaternion(r.quaternion_wxyz)?,
        sigma: r.sigma(),
        source: Source::Reference,
    })
}

/// The contract's name of a controller mode.
pub fn control_mode(m: Mode) -> ControlMode {
    match m {
        Mode::Idle => ControlMode::Idle,
        Mode::Search => ControlMode::Search,
        Mode::Acquire => ControlMode::Acquire,
        Mode::Hover => ControlMode::Hover,
        Mode::Descend => ControlMode::Descend,
        Mode::Touchdown => ControlMode::Touchdown,
        Mode::Hold => ControlMode::Hold,
        Mode::Climb => ControlMode::Climb,
    }
}

/// A controller command as the message of the control service.
pub fn command_msg(c: &Command, sequence: u64, pose_sequence: u64, t_ns: u64) -> ControlCommand {
    let q = c.attitude.quaternion();
    ControlCommand {
        sequence,
        t_ns,
        pose_sequence,
        pose_capture_ns: c.pose_capture_ns,
        publish_ns: 0,
        position_setpoint: c.position_setpoint.into(),
        velocity_setpoint: c.velocity_setpoint.into(),
        attitude_wxyz: [q.w, q.i, q.j, q.k],
        yaw_setpoint: c.yaw_setpoint,
        thrust: c.thrust_n,
        mode: control_mode(c.mode) as u32,
        flags: if c.valid { CMD_STATE_VALID } else { 0 },
    }
}

/// What the simulated autopilot is asked to track; `None` for a corrupt command.
pub fn attitude_target(c: &ControlCommand) -> Option<AttitudeTarget> {
    let attitude = unit_quaternion(c.attitude_wxyz)?;
    c.thrust.is_finite().then_some(AttitudeTarget {
        attitude,
        thrust_n: c.thrust,
    })
}

/// A pose (camera in T, or T in the world) as a reference message of `source`.
pub fn pose_msg(
    pose: &Isometry3<f64>,
    velocity: Option<Vector3<f64>>,
    sequence: u64,
    t_ns: u64,
    source: shm_config::ReferenceSource,
) -> ReferencePose {
    let mut q = *pose.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    ReferencePose {
        sequence,
        t_ns,
        sensor_t_ns: t_ns,
        publish_ns: shm_config::monotonic_ns(),
        position: pose.translation.vector.into(),
        quaternion_wxyz: [q.w, q.i, q.j, q.k],
        velocity: velocity.map(Into::into).unwrap_or_default(),
        source: source as u32,
        flags: if velocity.is_some() {
            shm_config::REF_HAS_VELOCITY
        } else {
            0
        },
        ..ReferencePose::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrupt_quaternions_and_refused_poses_give_no_measurement() {
        let mut p = PoseMsg {
            valid: 1,
            quaternion_wxyz: [0.0, 1.0, 0.0, 0.0],
            position: [0.1, 0.2, 0.9],
            capture_ns: 5,
            ..Default::default()
        };
        let m = vision(&p).unwrap();
        assert_eq!(m.position, Vector3::new(0.1, 0.2, 0.9));
        // R_TC of the level camera: camera z (optical axis) points down T's -Z.
        let down = m.rotation * Vector3::z();
        assert!((down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        p.quaternion_wxyz = [f64::NAN, 0.0, 0.0, 0.0];
        assert!(vision(&p).is_none());
        p.quaternion_wxyz = [0.0, 0.0, 0.0, 0.0];
        assert!(vision(&p).is_none());
        p.quaternion_wxyz = [0.0, 1.0, 0.0, 0.0];
        p.valid = 0;
        assert!(vision(&p).is_none());
        let r = ReferencePose {
            flags: shm_config::REF_POSITION_ONLY,
            ..Default::default()
        };
        assert!(reference(&r).is_none());
    }

    #[test]
    fn a_command_survives_the_message_and_becomes_the_same_attitude_target() {
        let att = UnitQuaternion::from_euler_angles(0.05, -0.02, 0.3);
        let c = Command {
            mode: Mode::Descend,
            attitude: att,
            thrust_n: 19.6,
            position_setpoint: Vector3::new(0.1575, 0.0597, 0.7),
            velocity_setpoint: Vector3::new(0.0, 0.3, -0.1),
            yaw_setpoint: 0.0,
            pose_capture_ns: 1_000,
            valid: true,
        };
        let msg = command_msg(&c, 7, 3, 1_500);
        assert_eq!(msg.mode(), Some(ControlMode::Descend));
        assert_eq!(msg.capture_to_command_ns(), 500);
        assert_eq!(msg.flags & CMD_STATE_VALID, CMD_STATE_VALID);
        let t = attitude_target(&msg).unwrap();
        assert!(t.attitude.angle_to(&att) < 1e-12);
        assert_eq!(t.thrust_n, 19.6);
        let bad = ControlCommand {
            thrust: f64::INFINITY,
            ..msg
        };
        assert!(attitude_target(&bad).is_none());
    }
}
