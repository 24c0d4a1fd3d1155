//! The `bridge` process, a thin shell around the `bridge` library: sockets, the
//! shared-memory services, counters and the loop.
//!
//! Modules:
//! - [`rig`]: the `[bridge]` config tables as the library's rigs and trackers.
//! - [`outlet`]: references and carrier states as messages; receive->publish latency.
//! - [`service`]: the loop: every input on one thread, woken by `mio`.
//! - [`log`]: `bridge log`, references as truth.csv rows.

pub mod log;
pub mod outlet;
pub mod rig;
pub mod service;
