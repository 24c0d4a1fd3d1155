//! Closed-loop landings on a simulated clock: the simulated quadrotor and carrier
//! (`vehicle_sim`), the synthetic camera (`capture::synth`), the moire estimator and
//! the landing controller in one loop, in one process, lock-stepped and faster than
//! real time. The same libraries the real-time processes run, so a test or a sweep
//! here measures the system, not a model of it.
//!
//! Modules:
//! - [`config`]: `FlightConfig`, the thesis's chapter 5 scenarios and their overrides.
//! - [`clock`]: exact periodic schedules on the nanosecond simulated clock.
//! - [`vision`]: the synthetic camera and the estimator as one sensor.
//! - [`carrier_link`]: the carrier's velocity, direct or through the Vicon wire format.
//! - [`fly`]: `fly`, the event loop of one flight.
//! - [`log`]: the flight's record (frames, controller steps, touchdown).
//! - [`summary`]: figures of merit against truth, and their text table.
//! - [`write`]: the log as CSV.
//! - [`mcap_log`]: the log as MCAP, topics for Foxglove's plot and 3D panels.
//! - [`plot`]: per-axis time plots like the thesis's figures 5-3, 5-5 and 5-9.
//! - [`sweep`]: many seeds of one flight, per-seed summaries and their aggregate.

pub mod carrier_link;
pub mod clock;
pub mod config;
pub mod fly;
pub mod log;
pub mod mcap_log;
pub mod plot;
pub mod summary;
pub mod sweep;
pub mod vision;
pub mod write;

pub use config::{ConfigError, EstimateDelay, FlightConfig, ReferencePolicy, ScenarioKind};
pub use fly::{fly, FlightError, Progress};
pub use log::{FlightLog, FrameRow, StepRow, TouchdownRecord};
pub use mcap_log::{write_mcap, McapCounts, McapLogError};
pub use plot::plot_flight;
pub use summary::{Summary, SummaryOptions};
pub use sweep::{sweep, sweep_with_logs, Aggregate, SweepProgress, SweepReport};
pub use write::write_csv;
