//! The shared-memory contract of the ground station: what crosses process
//! boundaries, under which names, with which limits. Every process of the set (frame
//! source, estimator, monitor, recorder, launcher) links this crate, so they agree by
//! construction.
//!
//! Modules, one job each:
//! - [`messages`]: `#[repr(C)]` zero-copy message types (frames, poses, references, commands).
//! - [`clock`]: the CLOCK_MONOTONIC nanosecond clock all stage stamps use.
//! - [`names`]: the process-set prefix and every service name.
//! - [`config`]: the system config file (TOML), validated, naming bad keys.
//! - [`bus`]: opening the services with identical QoS; dead-node and file cleanup.
//! - [`sched`]: real-time scheduling of the time-critical processes.

pub mod bus;
pub mod clock;
pub mod config;
pub mod messages;
pub mod names;
pub mod sched;

pub use bus::{Bus, BusError, LeftoverGuard};
pub use clock::monotonic_ns;
pub use config::{ConfigError, ServiceLimits, SourceConfig, SystemConfig};
pub use messages::{
    ControlCommand, ControlMode, FrameHeader, IntegerSourceCode, PixelFormat, PoseMsg,
    ReferencePose, ReferenceSource,
};
pub use names::{Prefix, ServiceNames};

/// Exit code by which a process of the set says its setup failed (bad config,
/// missing input or device): restarting cannot help, so the launcher does not.
/// Any other failure exits 1 and is restarted.
pub const EXIT_SETUP: u8 = 2;
