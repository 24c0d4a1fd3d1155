//! The landing controller's `ControlCommand` as the recorder's `/command` message:
//! JSON with named fields (mode by name, the attitude in Foxglove's quaternion slots)
//! so that Foxglove's plot panel shows the commands beside the poses they came from.

use crate::foxglove::{Quaternion, Time, Vector3};
use shm_config::messages::{ControlCommand, CMD_STATE_VALID};

pub const COMMAND_SCHEMA_NAME: &str = "groundstation.ControlCommand";

/// One command, as recorded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CommandJson {
    /// When the command was computed.
    pub timestamp: Time,
    pub sequence: u64,
    /// The mode's name ("unknown(N)" for a code this build does not know).
    pub mode: String,
    /// Camera position setpoint in T, m, and velocity setpoint, m/s.
    pub position_setpoint: Vector3,
    pub velocity_setpoint: Vector3,
    /// Camera yaw setpoint of the conventions, rad.
    pub yaw_setpoint: f64,
    /// Desired R_TB.
    pub attitude: Quaternion,
    /// Collective thrust, N.
    pub thrust_n: f64,
    /// The controller had a state estimate it trusts.
    pub valid: bool,
    pub pose_sequence: u64,
    /// Capture time of the newest pose used (0: none) and the send time, ns.
    pub pose_capture_ns: u64,
    pub publish_ns: u64,
    /// Capture of that pose to the command, ms (0 without a pose).
    pub capture_to_command_ms: f64,
}

fn vec3(v: [f64; 3]) -> Vector3 {
    Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

impl CommandJson {
    pub fn of(c: &ControlCommand) -> Self {
        let [w, x, y, z] = c.attitude_wxyz;
        CommandJson {
            timestamp: Time::from_ns(c.t_ns),
            sequence: c.sequence,
            mode: c
                .mode()
                .map_or_else(|| format!("unknown({})", c.mode), |m| m.name().to_string()),
            position_setpoint: vec3(c.position_setpoint),
            velocity_setpoint: vec3(c.velocity_setpoint),
            yaw_setpoint: c.yaw_setpoint,
            attitude: Quaternion { x, y, z, w },
            thrust_n: c.thrust,
            valid: c.flags & CMD_STATE_VALID != 0,
            pose_sequence: c.pose_sequence,
            pose_capture_ns: c.pose_capture_ns,
            publish_ns: c.publish_ns,
            capture_to_command_ms: c.capture_to_command_ns() as f64 / 1e6,
        }
    }
}

pub const COMMAND_SCHEMA: &str = r#"{
  "title": "groundstation.ControlCommand",
  "description": "A command of the landing controller (MAVLink SET_ATTITUDE_TARGET and its setpoints), target-frame axes, SI units",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "sequence": {"type": "integer"},
    "mode": {"type": "string", "description": "idle, search, acquire, hover, descend, touchdown, hold, climb, disarmed"},
    "position_setpoint": {"type": "object", "description": "camera position setpoint in T, m",
      "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
    "velocity_setpoint": {"type": "object", "description": "m/s",
      "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
    "yaw_setpoint": {"type": "number", "description": "rad"},
    "attitude": {"type": "object", "description": "desired R_TB",
      "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}},
    "thrust_n": {"type": "number"},
    "valid": {"type": "boolean", "description": "the controller had a state estimate it trusts"},
    "pose_sequence": {"type": "integer"},
    "pose_capture_ns": {"type": "integer"},
    "publish_ns": {"type": "integer"},
    "capture_to_command_ms": {"type": "number"}
  }
}"#;
