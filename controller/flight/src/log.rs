//! The record of one flight: a row per camera frame, a row per controller step and
//! the touchdown. Truth sits beside every estimate so that every figure of merit is
//! computed against the simulator, never against what the controller believed.

use crate::config::FlightConfig;
use crate::vision::FrameSource;
use controller::Mode;
use estimator::{Pose, Reason};
use nalgebra::{UnitQuaternion, Vector2, Vector3};

/// One camera frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameRow {
    /// Capture time, ns on the simulated clock.
    pub t_ns: u64,
    /// The camera in T, from the simulator.
    pub truth: Pose,
    /// The estimator's pose (None when it refused the frame).
    pub estimate: Option<Pose>,
    /// Why the frame gave no pose.
    pub reason: Option<Reason>,
    pub source: FrameSource,
    /// Every light and strip inside the image (truth pose).
    pub in_view: bool,
    /// When the pose (or refusal) reached the controller, ns.
    pub delivered_ns: u64,
}

impl FrameRow {
    pub fn valid(&self) -> bool {
        self.estimate.is_some()
    }
}

/// One controller step.
#[derive(Debug, Clone, Copy)]
pub struct StepRow {
    pub t_ns: u64,
    pub mode: Mode,
    /// Camera position setpoint in T, metres, and its yaw (CONVENTIONS sense), rad.
    pub setpoint: Vector3<f64>,
    pub yaw_setpoint: f64,
    /// Commanded R_TB and collective thrust, N.
    pub attitude: UnitQuaternion<f64>,
    pub thrust_n: f64,
    /// The command rests on a current pose.
    pub command_valid: bool,
    /// The controller's estimate of the camera position and velocity in T.
    pub estimated_position: Option<Vector3<f64>>,
    pub estimated_velocity: Option<Vector3<f64>>,
    /// The simulator's camera pose in T and its velocity relative to T.
    pub truth: Pose,
    pub truth_velocity: Vector3<f64>,
}

/// The first contact of the gear.
#[derive(Debug, Clone, Copy)]
pub struct TouchdownRecord {
    pub t_ns: u64,
    /// The camera in T at contact (simulator).
    pub camera: Pose,
    /// On the landing surface (true) or the floor.
    pub on_surface: bool,
    /// Speed of the touching foot towards the surface, m/s.
    pub vertical_speed: f64,
    /// Horizontal speed of the foot relative to the surface, m/s.
    pub horizontal_speed: f64,
    /// The target in view on every frame from the first valid pose to contact.
    pub target_in_view_throughout: bool,
}

/// The whole flight.
#[derive(Debug, Clone)]
pub struct FlightLog {
    pub config: FlightConfig,
    /// The plan's camera setpoint (commanded point and hover height).
    pub commanded: Vector3<f64>,
    /// The controller's lost timeout, s: how long without a valid pose means lost.
    pub lost_timeout_s: f64,
    pub frames: Vec<FrameRow>,
    pub steps: Vec<StepRow>,
    pub touchdown: Option<TouchdownRecord>,
    /// Simulated time flown, s.
    pub flown_s: f64,
    /// Carrier reports the controller refused, setpoints the autopilot refused.
    pub carrier_refused: u64,
    pub setpoints_refused: u64,
}

impl FlightLog {
    /// The commanded point in T (x, y), metres.
    pub fn commanded_xy(&self) -> Vector2<f64> {
        self.commanded.xy()
    }
}
