//! The messages that cross the controller's boundary: poses in, commands and telemetry
//! out. Kept apart from the logic so the node, the simulator and the tests share one
//! definition and none of them depends on how the controller works inside.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Where a pose comes from. Vision is the sensor the landing relies on; a reference
/// (motion capture, the simulator's truth, a GNSS-derived pose) only steers the vehicle
/// while vision is not available (search, target lost).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Source {
    Vision,
    Reference,
}

/// One pose of the camera in the target frame T (CONVENTIONS.md), stamped with the
/// time its image was captured, not the time it arrived: the difference is the
/// latency the state estimator compensates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Capture time of the image (middle row for a rolling shutter), ns, on the same
    /// clock as every `now_ns` given to the controller.
    pub capture_ns: u64,
    /// Camera optical centre in T, metres.
    pub position: Vector3<f64>,
    /// R_TC: camera vectors into T.
    pub rotation: UnitQuaternion<f64>,
    /// One-sigma uncertainty: x, y, z (m), roll, pitch, yaw (rad). `None`: the
    /// configured default of the source.
    pub sigma: Option<[f64; 6]>,
    pub source: Source,
}

/// Flight mode. The mode decides where the setpoint goes and which poses steer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Disarmed: thrust 0. Entered after touchdown.
    Idle,
    /// Target not in view: fly to the plan's setpoint on reference poses.
    Search,
    /// Vision poses arriving: counting consecutive valid ones before trusting them.
    Acquire,
    /// Holding the plan's setpoint on vision.
    Hover,
    /// Setpoint height ramping down, only while the tracking error is inside the cone.
    Descend,
    /// Contact detected: thrust ramping to zero before disarming.
    Touchdown,
    /// Target lost: holding (on the reference if fresh, else level at hover thrust).
    Hold,
    /// Target lost for longer than the climb timeout: climbing, never descending.
    Climb,
}

/// One output of `Controller::step`: what the autopilot is asked to do, in the form
/// of MAVLink's SET_ATTITUDE_TARGET (attitude + collective thrust), plus the context
/// a log or a safety monitor needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub mode: Mode,
    /// Desired R_TB: body (FLU) vectors into T axes.
    pub attitude: UnitQuaternion<f64>,
    /// Collective thrust along +z_B, newtons.
    pub thrust_n: f64,
    /// Camera position setpoint in T, metres.
    pub position_setpoint: Vector3<f64>,
    /// Velocity setpoint (feed-forward) relative to T, m/s.
    pub velocity_setpoint: Vector3<f64>,
    /// Camera yaw setpoint in the sense of CONVENTIONS.md (body heading = -yaw), rad.
    pub yaw_setpoint: f64,
    /// Capture stamp of the newest pose the estimate behind this command used, ns
    /// (0 before any).
    pub pose_capture_ns: u64,
    /// True when the command rests on a current pose (one within the lost timeout).
    /// False for blind holds/climbs, idle and the non-finite fallback: still safe to
    /// send, but not tracking anything.
    pub valid: bool,
}

/// What happened to the last pose offered to the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Fusion {
    /// Nothing offered yet.
    None,
    /// Started (or restarted) the filter from this pose.
    Initialised,
    /// Fused; squared Mahalanobis distance of the innovation.
    Accepted { mahalanobis2: f64 },
    /// Refused by the innovation gate.
    Gated { mahalanobis2: f64 },
    /// Captured before a pose already fused, or before the kept command history.
    Stale,
    /// Captured implausibly far after the newest known time.
    Future,
    /// Non-finite or absurd numbers.
    Malformed,
}

/// A snapshot of the controller for logs and plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    pub now_ns: u64,
    pub mode: Mode,
    /// Estimated camera position in T, metres (None before any pose).
    pub position: Option<Vector3<f64>>,
    /// Estimated velocity relative to T, m/s.
    pub velocity: Option<Vector3<f64>>,
    /// Estimated disturbance acceleration (wind, carrier residual), m/s^2.
    pub disturbance: Option<Vector3<f64>>,
    pub position_setpoint: Vector3<f64>,
    /// Innovation of the last fused or gated pose (measured - predicted), metres.
    pub innovation: Option<Vector3<f64>>,
    pub last_fusion: Fusion,
    /// Horizontal tracking error and the cone radius allowed at this height, metres.
    pub tracking_error: f64,
    pub cone_radius: f64,
    /// Estimated carrier velocity in T axes, m/s.
    pub carrier_velocity: Vector3<f64>,
    /// Counters since start.
    pub refused: u64,
    pub gated: u64,
}
