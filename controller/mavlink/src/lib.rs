//! The vehicle link over MAVLink 2, sans-io: what the ground station tells the
//! autopilot (landing target, vision position, setpoints, heartbeat, timesync) and
//! what it reads back (heartbeat, local position, attitude), as bytes in and out.
//!
//! No sockets and no clock: the process owns the UDP socket or serial port, passes
//! received bytes to [`Link::receive`] with the time, and sends whatever
//! [`Link::poll`] returns. Per autopilot profile ([`Profile`]):
//! - PX4: LANDING_TARGET in MAV_FRAME_LOCAL_NED (absolute, from the vehicle's own
//!   LOCAL_POSITION_NED and ATTITUDE near the capture time; not sent until those are
//!   fresh), optional offboard SET_POSITION_TARGET_LOCAL_NED.
//! - ArduPilot: LANDING_TARGET in MAV_FRAME_BODY_FRD with `distance > 0`.
//! - Both: VISION_POSITION_ESTIMATE or ODOMETRY in the vision frame (x = X_T, y = -Y_T,
//!   z = -Z_T: "north" is the target's X, not geographic), HEARTBEAT and TIMESYNC at 1 Hz.
//!
//! Modules:
//! - [`config`]: `LinkConfig` (serde, validated), profiles and message choices.
//! - [`estimate`]: the validated inputs, `Estimate` (camera pose in T) and `Setpoint`.
//! - [`geometry`]: frame algebra between T, camera, body FRD, vision frame and local NED.
//! - [`framing`]: bytes to messages, every rejected byte counted by reason.
//! - [`timesync`]: TIMESYNC answers and the filtered clock-offset estimate.
//! - [`vehicle`]: the autopilot's heartbeat, local position and attitude histories.
//! - [`outgoing`]: the messages we send and their MAVLink 2 encoding.
//! - [`link`]: the `Link` state machine tying them together.

pub mod config;
pub mod estimate;
pub mod framing;
pub mod geometry;
pub mod link;
pub mod outgoing;
pub mod timesync;
pub mod vehicle;

pub use config::{ConfigError, EstimateMessage, LinkConfig, Profile, StampClock};
pub use estimate::{Estimate, InputError, Setpoint};
pub use framing::ParseCounts;
pub use link::{Link, LinkStatus, SendCounts};
pub use timesync::TimesyncCounts;
pub use vehicle::{HeartbeatInfo, VehicleCounts};

/// The `mavlink` crate this link is built on, for its message and enum types.
pub use mavlink;
