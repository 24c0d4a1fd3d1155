//! The messages we send, built from geometry, and their encoding as MAVLink 2 frames.

use mavlink::dialects::common::{
    LandingTargetType, MavAutopilot, MavBool, MavEstimatorType, MavFrame, MavMessage, MavModeFlag,
    MavState, MavType, PositionTargetTypemask, HEARTBEAT_DATA, LANDING_TARGET_DATA, ODOMETRY_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA, VISION_POSITION_ESTIMATE_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::geometry::{angular_size, diagonal_covariance, image_angles, wxyz};

/// Our HEARTBEAT: an onboard controller, not an autopilot.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A TIMESYNC request (`tc1 = 0`) or answer.
pub fn timesync(tc1: i64, ts1: i64, target_system: u8, target_component: u8) -> MavMessage {
    MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1,
        ts1,
        target_system,
        target_component,
    })
}

/// What a LANDING_TARGET says, independent of frame.
pub struct TargetFix {
    /// Stamp, µs.
    pub time_usec: u64,
    /// Landing point from the camera, in C (for the image angles).
    pub in_camera: Vector3<f64>,
    /// Landing point from the body origin, in FRD (distance, and the BODY_FRD position).
    pub in_body: Vector3<f64>,
    /// Target size in T (X, Y), m.
    pub size_m: Option<[f64; 2]>,
}

/// LANDING_TARGET in `frame` with position `xyz` and target orientation `q_frame_t`.
pub fn landing_target(
    fix: &TargetFix,
    frame: MavFrame,
    xyz: &Vector3<f64>,
    q_frame_t: &UnitQuaternion<f64>,
) -> MavMessage {
    let (angle_x, angle_y) = image_angles(&fix.in_camera);
    let distance = fix.in_body.norm();
    let (size_x, size_y) = fix.size_m.map_or((0.0, 0.0), |[sx, sy]| {
        let d = fix.in_camera.norm();
        (angular_size(sx, d), angular_size(sy, d))
    });
    MavMessage::LANDING_TARGET(LANDING_TARGET_DATA {
        time_usec: fix.time_usec,
        angle_x: angle_x as f32,
        angle_y: angle_y as f32,
        distance: distance as f32,
        size_x: size_x as f32,
        size_y: size_y as f32,
        target_num: 0,
        frame,
        x: xyz.x as f32,
        y: xyz.y as f32,
        z: xyz.z as f32,
        q: wxyz(q_frame_t),
        mavtype: LandingTargetType::LANDING_TARGET_TYPE_VISION_FIDUCIAL,
        position_valid: MavBool::MAV_BOOL_TRUE,
    })
}

/// VISION_POSITION_ESTIMATE of the body in the vision frame, with diagonal covariance
/// from the (vision-frame) sigmas.
pub fn vision_position_estimate(
    usec: u64,
    x_vb: &Isometry3<f64>,
    sigma_v: &[f64; 6],
) -> MavMessage {
    let p = x_vb.translation.vector;
    let (roll, pitch, yaw) = x_vb.rotation.euler_angles();
    MavMessage::VISION_POSITION_ESTIMATE(VISION_POSITION_ESTIMATE_DATA {
        usec,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        covariance: diagonal_covariance(sigma_v),
        reset_counter: 0,
    })
}

/// ODOMETRY of the body (FRD) in the vision frame (MAV_FRAME_LOCAL_FRD: a local frame
/// with arbitrary heading, which is what V is); velocity unknown, so NaN, with the
/// velocity covariance's first element NaN as the message definition asks.
pub fn odometry(time_usec: u64, x_vb: &Isometry3<f64>, sigma_v: &[f64; 6]) -> MavMessage {
    let p = x_vb.translation.vector;
    let mut velocity_covariance = [0.0f32; 21];
    velocity_covariance[0] = f32::NAN;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: wxyz(&x_vb.rotation),
        vx: f32::NAN,
        vy: f32::NAN,
        vz: f32::NAN,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: diagonal_covariance(sigma_v),
        velocity_covariance,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
        quality: 0,
    })
}

/// Type mask of a position-only setpoint: ignore velocity, acceleration, yaw, yaw rate.
pub fn position_only_mask() -> PositionTargetTypemask {
    PositionTargetTypemask::all()
        - PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
        - PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
        - PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
        - PositionTargetTypemask::POSITION_TARGET_TYPEMASK_FORCE_SET
}

/// SET_POSITION_TARGET_LOCAL_NED, position only.
pub fn position_setpoint(
    time_boot_ms: u32,
    p_ned: &Vector3<f64>,
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: p_ned.x as f32,
        y: p_ned.y as f32,
        z: p_ned.z as f32,
        type_mask: position_only_mask(),
        target_system,
        target_component,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
    })
}

/// Encodes messages as MAVLink 2 frames from one sender, numbering them.
#[derive(Debug, Clone)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl Encoder {
    /// An encoder for sender (`system_id`, `component_id`).
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    /// One frame, as the bytes of one datagram.
    pub fn encode(&mut self, message: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(
            MavHeader {
                system_id: u32::from(self.system_id),
                component_id: self.component_id,
                sequence: self.sequence,
            },
            message,
        );
        self.sequence = self.sequence.wrapping_add(1);
        raw.raw_bytes().to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_only_mask_is_3576() {
        // 8|16|32 (velocity) + 64|128|256 (acceleration) + 1024 (yaw) + 2048 (yaw rate).
        assert_eq!(position_only_mask().bits(), 3576);
    }

    #[test]
    fn sequence_numbers_increase_and_wrap() {
        let mut enc = Encoder::new(1, 197);
        for k in 0..300u32 {
            let f = enc.encode(&heartbeat());
            assert_eq!(f[4], (k % 256) as u8);
            assert_eq!((f[5], f[6]), (1, 197));
        }
    }
}
