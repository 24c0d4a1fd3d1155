//! The controller member's processes, thin shells around the pure libraries
//! (`controller`, `vehicle-sim`, `mavlink-link`, `flight`).
//!
//! Modules:
//! - [`args`]: the `--config` / `--prefix` command line and the process's setup.
//! - [`convert`]: shared-memory messages to and from the libraries' types.
//! - [`pilot`]: the `controller` process loop: poses in, commands out, on a WaitSet.
//! - [`autopilot`]: the MAVLink UDP link to a real autopilot, beside the controller.
//! - [`vehicle`]: the `vehicle` process loop: the simulated x500 and carrier in real time.

pub mod args;
pub mod autopilot;
pub mod convert;
pub mod pilot;
pub mod vehicle;
