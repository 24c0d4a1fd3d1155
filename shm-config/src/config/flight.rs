//! The `[controller]` and `[vehicle]` tables: the landing controller's process, its
//! link to a real autopilot, and the simulated vehicle that stands in for one.
//!
//! The control law, the simulated world and the MAVLink link each own their
//! configuration type in their pure library; these tables only say which processes
//! run, how fast, and where their sockets point, and embed the libraries' types, so a
//! misspelt key anywhere in the file is refused by name.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};

/// The landing controller process (`controller`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerProcess {
    /// Start the controller with the set.
    pub enabled: bool,
    /// Steps (commands) a second besides the one after every pose, 10..=1000.
    pub rate_hz: f64,
    /// Hand the reference service's poses (bridge, truth) to the controller, which
    /// steers on them only where vision is not available (search, target lost).
    pub use_reference: bool,
    /// Hold each pose this long before the control law sees it, ms (0..=200): the
    /// thesis flew with 50-100 ms from capture to command; this reproduces it.
    pub added_latency_ms: f64,
    /// The control law, the mission plan and the state estimator's tuning.
    pub law: controller::ControllerConfig,
    /// A real autopilot over MAVLink (UDP); absent: commands stay on the set.
    pub mavlink: Option<MavlinkOutput>,
}

impl Default for ControllerProcess {
    fn default() -> Self {
        Self {
            enabled: false,
            rate_hz: 50.0,
            use_reference: true,
            added_latency_ms: 0.0,
            law: controller::ControllerConfig::default(),
            mavlink: None,
        }
    }
}

/// Where the autopilot is and what the link tells it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MavlinkOutput {
    /// Our UDP socket (e.g. 127.0.0.1:14550 beside a SITL autopilot).
    pub bind: SocketAddr,
    /// The autopilot's UDP address; datagrams from any other address are dropped.
    pub autopilot: SocketAddr,
    #[serde(default)]
    pub link: mavlink_link::LinkConfig,
}

/// The simulated vehicle process (`vehicle`): quadrotor, autopilot, wind and carrier
/// in real time, publishing where the camera is (for `synth live --follow-vehicle`) and
/// speaking Vicon's UDP stream to the bridge like a motion-capture system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleProcess {
    /// Start the simulated vehicle with the set (it then ends the set when it ends).
    pub enabled: bool,
    /// Camera poses a second on the vehicle service, 10..=2000.
    pub publish_hz: f64,
    /// Where to send Vicon Tracker datagrams of the vehicle and carrier bodies
    /// (the bridge's `[bridge.vicon] bind`); absent: none sent.
    pub vicon_to: Option<SocketAddr>,
    /// Vicon datagrams a second, 10..=1000.
    pub vicon_hz: f64,
    /// Vicon object names of the vehicle and of the carrier.
    pub vehicle_body: String,
    pub carrier_body: String,
    /// Publish the carrier's true pose and velocity on the carrier service (when no
    /// bridge tracks it).
    pub publish_carrier: bool,
    /// Publish the camera's true pose on the reference service (a perfect motion
    /// capture, when no bridge runs).
    pub publish_truth: bool,
    /// End the flight this long after the vehicle came to rest, s.
    pub end_after_landed_s: f64,
    /// End the flight after this long whatever happened, s.
    pub max_flight_s: f64,
    /// The simulated world: airframe, autopilot, mount, carrier, wind, start.
    pub world: vehicle_sim::WorldConfig,
}

impl Default for VehicleProcess {
    fn default() -> Self {
        Self {
            enabled: false,
            publish_hz: 200.0,
            vicon_to: None,
            vicon_hz: 100.0,
            vehicle_body: "quad".into(),
            carrier_body: "carrier".into(),
            publish_carrier: false,
            publish_truth: false,
            end_after_landed_s: 1.0,
            max_flight_s: 120.0,
            world: vehicle_sim::WorldConfig::default(),
        }
    }
}

fn rate(key: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), (&'static str, String)> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err((key, format!("must be in [{lo}, {hi}], got {v}")))
    }
}

impl ControllerProcess {
    /// Checks the values serde cannot: `Err((key, why))`.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        rate("controller.rate_hz", self.rate_hz, 10.0, 1000.0)?;
        rate(
            "controller.added_latency_ms",
            self.added_latency_ms,
            0.0,
            200.0,
        )?;
        self.law
            .validate()
            .map_err(|e| ("controller.law", e.to_string()))?;
        if let Some(m) = &self.mavlink {
            m.link
                .validate()
                .map_err(|e| ("controller.mavlink.link", e.to_string()))?;
        }
        Ok(())
    }
}

impl VehicleProcess {
    /// Checks the values serde cannot: `Err((key, why))`.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        rate("vehicle.publish_hz", self.publish_hz, 10.0, 2000.0)?;
        rate("vehicle.vicon_hz", self.vicon_hz, 10.0, 1000.0)?;
        rate(
            "vehicle.end_after_landed_s",
            self.end_after_landed_s,
            0.0,
            3600.0,
        )?;
        rate("vehicle.max_flight_s", self.max_flight_s, 0.1, 86_400.0)?;
        for (key, name) in [
            ("vehicle.vehicle_body", &self.vehicle_body),
            ("vehicle.carrier_body", &self.carrier_body),
        ] {
            if name.is_empty() || name.len() > 23 || !name.is_ascii() {
                return Err((
                    key,
                    format!("must be 1..=23 ASCII characters (a Vicon object name), got `{name}`"),
                ));
            }
        }
        if self.vehicle_body == self.carrier_body {
            return Err((
                "vehicle.carrier_body",
                "must differ from vehicle.vehicle_body".into(),
            ));
        }
        self.world
            .validate()
            .map_err(|e| ("vehicle.world", e.to_string()))
    }
}
