//! The `[bridge]` table: where the reference bridge listens and what it tracks.
//!
//! Every input binds to an address the config names and takes datagrams only from the
//! addresses on its allow-list: nothing listens on all interfaces unless the config
//! says `0.0.0.0` (or `::`) itself. Bodies, mountings and the GPS survey are here too,
//! so the bridge turns what it hears into the camera pose in the target frame T.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// A rigid placement of one frame in another: position (m) and rotation as a unit
/// quaternion (w, x, y, z). Quaternions, not Euler angles: no convention to misread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    pub position: [f64; 3],
    #[serde(default = "identity_wxyz")]
    pub rotation_wxyz: [f64; 4],
}

fn identity_wxyz() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

impl Placement {
    pub const IDENTITY: Placement = Placement {
        position: [0.0; 3],
        rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
    };

    fn check(&self) -> Result<(), String> {
        let finite = self
            .position
            .iter()
            .chain(&self.rotation_wxyz)
            .all(|v| v.is_finite());
        let n2: f64 = self.rotation_wxyz.iter().map(|v| v * v).sum();
        if !finite {
            return Err("has a non-finite value".into());
        }
        if (n2.sqrt() - 1.0).abs() > 1e-3 {
            return Err(format!(
                "rotation_wxyz must be a unit quaternion, its norm is {:.6}",
                n2.sqrt()
            ));
        }
        Ok(())
    }
}

/// The default camera mounting: body FLU (x forward, y left, z up), camera looking
/// down with its x along the body's x (R_BC = diag(1, -1, -1), the quaternion
/// (0, 1, 0, 0)), 5 cm below the body origin.
pub fn default_camera_in_body() -> Placement {
    Placement {
        position: [0.0, 0.0, -0.05],
        rotation_wxyz: [0.0, 1.0, 0.0, 0.0],
    }
}

/// The bridge process and its inputs; absent inputs are off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Start the bridge with the set.
    pub enabled: bool,
    /// A source silent for this long is flagged stale (and its references stop), ms.
    pub stale_timeout_ms: u64,
    /// Seconds between the bridge's printed counters (received, published, dropped per
    /// reason); 0: never.
    pub report_period_s: f64,
    /// Also publish the camera pose of each input on the reference service (false:
    /// only the carrier service, e.g. when the truth already goes there).
    pub publish_reference: bool,
    pub vicon: Option<MocapInput>,
    pub optitrack: Option<MocapInput>,
    pub gps: Option<GpsInput>,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            stale_timeout_ms: 200,
            report_period_s: 5.0,
            publish_reference: true,
            vicon: None,
            optitrack: None,
            gps: None,
        }
    }
}

/// A motion-capture stream (Vicon Tracker UDP, OptiTrack NatNet).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapInput {
    /// Where to listen: Vicon's default port is 51001, NatNet's data port 1511.
    pub bind: SocketAddr,
    /// Source addresses datagrams are taken from; any other is dropped and counted.
    pub allow: Vec<IpAddr>,
    /// The vehicle's body name (Vicon object, NatNet rigid body name or `#<id>`).
    pub vehicle_body: String,
    /// The carrier's body name when the target moves and is tracked; absent: the
    /// target is where `target_in_world` says (surveyed).
    #[serde(default)]
    pub carrier_body: Option<String>,
    /// T in the mocap world, when no carrier body is tracked.
    #[serde(default)]
    pub target_in_world: Option<Placement>,
    /// T in the carrier body's frame.
    #[serde(default = "identity_placement")]
    pub target_in_carrier: Placement,
    /// The camera in the vehicle body's frame.
    #[serde(default = "default_camera_in_body")]
    pub camera_in_body: Placement,
    /// Frame period of the stream for its sensor time (Vicon frame numbers), s.
    #[serde(default = "default_mocap_period")]
    pub frame_period_s: f64,
    /// OptiTrack only: the NatNet version Motive streams, `[major, minor]` (3.0 to 4.x).
    #[serde(default = "default_natnet_version")]
    pub natnet_version: [u8; 2],
    /// OptiTrack only: Motive's up axis, `y` (its default) or `z`.
    #[serde(default = "default_up_axis")]
    pub up_axis: String,
}

fn default_natnet_version() -> [u8; 2] {
    [4, 1]
}
fn default_up_axis() -> String {
    "y".into()
}

fn identity_placement() -> Placement {
    Placement::IDENTITY
}
fn default_mocap_period() -> f64 {
    0.01
}

/// How GPS reaches the bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum GpsLink {
    /// gpsd's JSON on TCP (its port is 2947).
    Gpsd { address: SocketAddr },
    /// NMEA 0183 sentences, one per datagram or several, on UDP.
    NmeaUdp {
        bind: SocketAddr,
        allow: Vec<IpAddr>,
    },
    /// NMEA 0183 sentences from a TCP server (a receiver's or a serial-to-TCP bridge's).
    NmeaTcp { address: SocketAddr },
    /// NMEA 0183 sentences from a serial device (already set to its baud rate).
    NmeaSerial { device: PathBuf },
}

/// A GPS receiver on the vehicle and the survey of the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsInput {
    pub link: GpsLink,
    /// The target's origin (light B): WGS84 latitude, longitude (deg), ellipsoid height (m).
    pub origin: [f64; 3],
    /// The heading of T's X axis, degrees clockwise from true north.
    pub heading_deg: f64,
    /// The antenna in the vehicle body's frame.
    #[serde(default = "identity_placement")]
    pub antenna_in_body: Placement,
    /// The camera in the vehicle body's frame.
    #[serde(default = "default_camera_in_body")]
    pub camera_in_body: Placement,
}

impl BridgeConfig {
    /// Checks the values serde cannot: `Err((key, why))`.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if self.stale_timeout_ms == 0 || self.stale_timeout_ms > 60_000 {
            return Err((
                "bridge.stale_timeout_ms",
                format!("must be 1..=60000, got {}", self.stale_timeout_ms),
            ));
        }
        if !(self.report_period_s.is_finite() && self.report_period_s >= 0.0) {
            return Err((
                "bridge.report_period_s",
                format!("must be >= 0, got {}", self.report_period_s),
            ));
        }
        for (key, m) in [
            ("bridge.vicon", &self.vicon),
            ("bridge.optitrack", &self.optitrack),
        ] {
            if let Some(m) = m {
                m.check().map_err(|why| (key, why))?;
            }
        }
        if let Some(g) = &self.gps {
            g.check().map_err(|why| ("bridge.gps", why))?;
        }
        if self.enabled && self.vicon.is_none() && self.optitrack.is_none() && self.gps.is_none() {
            return Err((
                "bridge.enabled",
                "is true but no input is configured ([bridge.vicon], [bridge.optitrack] or [bridge.gps])"
                    .into(),
            ));
        }
        Ok(())
    }
}

impl MocapInput {
    fn check(&self) -> Result<(), String> {
        if self.allow.is_empty() {
            return Err(
                "`allow` is empty: no sender would be heard (list its address, e.g. \"127.0.0.1\")"
                    .into(),
            );
        }
        if self.vehicle_body.trim().is_empty() {
            return Err("`vehicle_body` is empty".into());
        }
        match (&self.carrier_body, &self.target_in_world) {
            (None, None) => {
                return Err(
                    "needs `carrier_body` (a tracked target) or `target_in_world` (a surveyed one)"
                        .into(),
                )
            }
            (Some(_), Some(_)) => {
                return Err("has both `carrier_body` and `target_in_world`: pick one".into())
            }
            _ => {}
        }
        for (what, p) in [
            ("target_in_world", self.target_in_world.as_ref()),
            ("target_in_carrier", Some(&self.target_in_carrier)),
            ("camera_in_body", Some(&self.camera_in_body)),
        ] {
            if let Some(p) = p {
                p.check().map_err(|why| format!("`{what}` {why}"))?;
            }
        }
        if !matches!(self.natnet_version, [3, _] | [4, _]) {
            return Err(format!(
                "`natnet_version` must be 3.x or 4.x, got {}.{}",
                self.natnet_version[0], self.natnet_version[1]
            ));
        }
        if !matches!(self.up_axis.as_str(), "y" | "z") {
            return Err(format!(
                "`up_axis` must be `y` or `z`, got `{}`",
                self.up_axis
            ));
        }
        if !(self.frame_period_s.is_finite() && self.frame_period_s > 0.0) {
            return Err(format!(
                "`frame_period_s` must be > 0, got {}",
                self.frame_period_s
            ));
        }
        Ok(())
    }
}

impl GpsInput {
    fn check(&self) -> Result<(), String> {
        let [lat, lon, h] = self.origin;
        if !(lat.is_finite() && lat.abs() <= 90.0 && lon.is_finite() && lon.abs() <= 180.0) {
            return Err(format!(
                "`origin` latitude/longitude out of range: {lat}, {lon}"
            ));
        }
        if !(h.is_finite() && h.abs() < 20_000.0) {
            return Err(format!("`origin` height out of range: {h}"));
        }
        if !self.heading_deg.is_finite() {
            return Err("`heading_deg` is not finite".into());
        }
        if let GpsLink::NmeaUdp { allow, .. } = &self.link {
            if allow.is_empty() {
                return Err("`link.allow` is empty: no sender would be heard".into());
            }
        }
        self.antenna_in_body
            .check()
            .map_err(|why| format!("`antenna_in_body` {why}"))?;
        self.camera_in_body
            .check()
            .map_err(|why| format!("`camera_in_body` {why}"))
    }
}
