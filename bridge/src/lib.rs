//! Reference ingestion: the poses an outside system (motion capture, GPS) measures,
//! parsed from their wire formats and brought into the target frame T of the
//! conventions. Pure: bytes and configuration in, references out; no sockets, no
//! shared memory, no clock (the `bridge` process in `bridge/node` owns those and
//! passes receive times in).
//!
//! Modules:
//! - [`reference`]: the output types, `Reference` (camera in T) and `CarrierState`, with source, times, quality.
//! - [`guard`]: allow-list of peers, drop reasons and counters, per-source staleness.
//! - [`vicon`]: Vicon Tracker UDP object stream, decoder and encoder.
//! - [`natnet`]: OptiTrack NatNet rigid bodies (via the `natnet` crate), named, z up.
//! - [`gps`]: the GNSS fix type both GPS inputs produce.
//! - [`nmea`]: NMEA 0183 GGA / RMC / GST sentences into fixes.
//! - [`gpsd`]: gpsd JSON (TPV / SKY / GST) into fixes.
//! - [`geodesy`]: WGS84 geodetic, ECEF and local ENU in closed form.
//! - [`frames`]: mocap bodies and GPS fixes to the camera in T; carrier velocity.
//! - [`lines`]: bounded line splitting of a byte stream (gpsd, NMEA over TCP or serial).
//! - [`tracker`]: one mocap stream over time: the configured bodies by name, reference and carrier out.

pub mod frames;
pub mod geodesy;
pub mod gps;
pub mod gpsd;
pub mod guard;
pub mod lines;
pub mod natnet;
pub mod nmea;
pub mod reference;
pub mod tracker;
pub mod vicon;

pub use guard::{AllowList, DropCounts, DropReason, Staleness};
pub use reference::{CarrierState, FixQuality, Quality, Reference, SensorTime, Source, UtcTime};
