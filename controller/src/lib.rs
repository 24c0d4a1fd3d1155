//! The landing controller: poses of the camera in the target frame in, thrust and
//! attitude setpoints out. Pure: no shared memory, no clock of its own (every call
//! is given the time), so the real-time process and the lock-stepped simulation run
//! the very same code.
//!
//! Modules:
//! - [`interface`]: the messages in and out (`Measurement`, `Command`, `Mode`, `Telemetry`).
//! - [`config`]: `ControllerConfig` and the mission `Plan`, with defaults and validation.
//! - [`state`]: velocity estimation: the latency-compensated Kalman filter and the thesis's Butterworth baseline.
//! - [`attitude`]: desired acceleration to (R_TB, thrust) within tilt and thrust limits.
//! - [`control`]: the position loop (PID with feed-forward and anti-windup).
//! - [`carrier`]: the carrier's velocity and acceleration from its reports.
//! - [`transient`]: the setpoint offset that flies out an abrupt carrier velocity step.
//! - [`modes`]: the flight-mode state machine (search, acquire, hover, descend, touchdown, lost).
//! - [`controller`]: `Controller`, the pieces wired together.

pub mod attitude;
pub mod carrier;
pub mod config;
pub mod control;
pub mod controller;
pub mod interface;
pub mod modes;
pub mod state;
pub mod transient;

pub use config::{ConfigError, ControllerConfig, EstimatorKind, Plan, PlanKind};
pub use controller::Controller;
pub use interface::{Command, Fusion, Measurement, Mode, Source, Telemetry};
