//! The simulated world of a landing: a quadrotor rigid body driven by four motors,
//! the autopilot's inner attitude loop, wind, and the carrier that moves the target.
//! Pure: stepped by the caller with an explicit time step, so the same model runs in
//! real time and lock-stepped, faster than real time.
//!
//! Frames: W (z up, mocap origin); T, the target frame of CONVENTIONS.md, level in W
//! at the carrier's heading; B, the body (FLU, origin at the CoG); C, the camera
//! (OpenCV), with R_BC = diag(1, -1, -1) so a level vehicle at heading 0 has the level
//! camera R_TC = diag(1, -1, -1).
//!
//! Figures and their sources: see [`params`] (x500 airframe, PX4-gazebo-models),
//! [`autopilot`] (PX4 parameter defaults), [`aero`] (Cheeseman-Bennett ground effect,
//! Gazebo rotor drag), [`wind`] (Gauss-Markov gusts), [`carrier`] (the thesis's
//! platform: 0.3 m/s over 1.5 m).
//!
//! Modules:
//! - [`params`]: the airframe's figures and the camera / gear mount.
//! - [`rigid_body`]: 6-DOF Newton-Euler state and its RK4 step.
//! - [`motor`]: the four motors' asymmetric first-order lag.
//! - [`mixer`]: quad-X allocation with roll/pitch-first desaturation.
//! - [`autopilot`]: PX4-style attitude P and rate PID, setpoint timeout failsafe.
//! - [`aero`]: ground effect, rotor drag, body drag.
//! - [`wind`]: mean wind plus seeded gusts.
//! - [`carrier`]: the moving target, its landing surface and the floor.
//! - [`contact`]: touchdown record and resting on what was touched.
//! - [`config`]: the world's configuration, its validation, the error type.
//! - [`world`]: everything stepped together; the API the controller tests use.
#![warn(missing_docs)]

pub mod aero;
pub mod autopilot;
pub mod carrier;
pub mod config;
pub mod contact;
pub mod mixer;
pub mod motor;
pub mod params;
pub mod rigid_body;
pub mod wind;
pub mod world;

pub use autopilot::{AttitudeTarget, AutopilotGains};
pub use carrier::CarrierConfig;
pub use config::{InitialState, SimError, WorldConfig};
pub use contact::Touchdown;
pub use params::{Mount, QuadrotorParams, GRAVITY};
pub use wind::WindConfig;
pub use world::World;
