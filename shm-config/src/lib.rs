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
//! - [`ports`]: typed publisher + notifier ([`Outlet`]) and subscriber + listener ([`Inlet`]).
//! - [`sched`]: real-time scheduling of the time-critical processes.
//! - [`testing`]: a prefix and a scratch directory per test, for every member's tests.
//! - [`node`]: a process's start: config and prefix, setup errors as exit code 2.
//! - [`wake`]: WaitSet loops that stop on SIGINT/SIGTERM only, not on any signal.

pub mod bus;
pub mod clock;
pub mod config;
pub mod messages;
pub mod names;
pub mod node;
pub mod ports;
pub mod sched;
pub mod testing;
pub mod wake;

pub use bus::{Bus, BusError, LeftoverGuard};
pub use clock::monotonic_ns;
pub use config::{ConfigError, ServiceLimits, SourceConfig, SystemConfig};
pub use messages::{
    ControlCommand, ControlMode, FrameHeader, IntegerSourceCode, PixelFormat, PoseMsg,
    ReferencePose, ReferenceSource, CMD_STATE_VALID, REF_HAS_SIGMA, REF_HAS_VELOCITY, REF_OCCLUDED,
    REF_POSITION_ONLY,
};
pub use names::{Prefix, ServiceNames};
pub use ports::{Inlet, Outlet};

/// Exit code by which a process of the set says its setup failed (bad config,
/// missing input or device): restarting cannot help, so the launcher does not.
/// Any other failure exits 1 and is restarted.
pub const EXIT_SETUP: u8 = 2;
