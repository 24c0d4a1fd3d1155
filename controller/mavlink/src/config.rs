//! The link's configuration: which autopilot, which ids, which messages, how fast.
//!
//! Deserialised from the system config (`deny_unknown_fields`, so a misspelt key is an
//! error rather than a silently ignored default) and checked by [`LinkConfig::validate`]
//! before a [`crate::Link`] is built from it.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which autopilot firmware is on the other end; it decides how the landing target is
/// expressed, because the two firmwares accept different LANDING_TARGET frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// PX4: LANDING_TARGET as an absolute position in the vehicle's MAV_FRAME_LOCAL_NED
    /// (PX4's `landing_target_estimator` only takes that frame), optionally offboard
    /// SET_POSITION_TARGET_LOCAL_NED setpoints.
    #[default]
    Px4,
    /// ArduPilot: LANDING_TARGET in MAV_FRAME_BODY_FRD with `distance > 0` (AC_PrecLand
    /// divides the vector by `distance` and drops the message when it is not positive).
    #[serde(rename = "ardupilot")]
    ArduPilot,
}

/// Which message carries the vehicle pose in the vision frame (see [`crate::geometry`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EstimateMessage {
    /// VISION_POSITION_ESTIMATE (#102): position, Euler angles, 21-entry covariance.
    #[default]
    VisionPositionEstimate,
    /// ODOMETRY (#331) in MAV_FRAME_LOCAL_FRD: position, quaternion, covariance; velocity unknown (NaN).
    Odometry,
    /// Send no pose estimate, only the landing target.
    None,
}

/// Which clock the `time_usec` stamps of outgoing messages are in.
///
/// Both PX4 (`MavlinkTimesync::sync_stamp`) and ArduPilot (`correct_offboard_timestamp`)
/// translate a companion's stamps into their own clock themselves, from the TIMESYNC
/// exchange they run with us; pre-translated stamps would be shifted twice. So the
/// default is our own clock; `autopilot` exists for receivers that do not translate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StampClock {
    /// Our monotonic clock (the estimator's capture time as given), in microseconds.
    #[default]
    Companion,
    /// Our capture time plus the TIMESYNC offset once it is known (our clock until then).
    Autopilot,
}

/// Everything the link needs to know that is not a message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// The autopilot firmware.
    pub profile: Profile,
    /// Our MAVLink system id (a companion usually shares the vehicle's).
    pub system_id: u8,
    /// Our MAVLink component id (default 197, MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY).
    pub component_id: u8,
    /// The autopilot's system id; messages from other systems are ignored.
    pub target_system: u8,
    /// The autopilot's component id (1 = MAV_COMP_ID_AUTOPILOT1); 0 takes any component.
    pub target_component: u8,
    /// Rate of LANDING_TARGET / pose estimate / setpoint messages, Hz, 10..=50.
    pub rate_hz: f64,
    /// The point to land on, in the target frame T, metres.
    pub landing_point_t: [f64; 3],
    /// Camera centre in the body frame FRD, metres.
    pub mount_t_bc_frd: [f64; 3],
    /// Which message carries the pose estimate.
    pub position_estimate: EstimateMessage,
    /// PX4 only: stream SET_POSITION_TARGET_LOCAL_NED from setpoints given in T.
    pub offboard_setpoints: bool,
    /// Oldest LOCAL_POSITION_NED / ATTITUDE (by our receive time) used for the PX4
    /// local-frame conversions, ms.
    pub max_vehicle_state_age_ms: u64,
    /// Oldest estimate (by capture time) still sent, ms.
    pub max_estimate_age_ms: u64,
    /// Oldest setpoint still streamed, ms: when the caller stops giving setpoints the
    /// stream stops, and PX4 leaves offboard by its own failsafe.
    pub max_setpoint_age_ms: u64,
    /// The autopilot counts as lost after this long without its HEARTBEAT, ms.
    pub heartbeat_timeout_ms: u64,
    /// TIMESYNC replies with a longer round trip are not used for the offset, ms.
    pub timesync_max_rtt_ms: u64,
    /// Clock of outgoing `time_usec` stamps.
    pub stamp_clock: StampClock,
    /// Physical size of the target (X, Y), metres, to fill LANDING_TARGET size_x/size_y
    /// as angles; `None` leaves them 0.
    pub target_size_m: Option<[f64; 2]>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            profile: Profile::Px4,
            system_id: 1,
            component_id: 197,
            target_system: 1,
            target_component: 1,
            rate_hz: 20.0,
            landing_point_t: [0.1575, 0.0597, 0.0],
            mount_t_bc_frd: [0.0, 0.0, 0.05],
            position_estimate: EstimateMessage::VisionPositionEstimate,
            offboard_setpoints: false,
            max_vehicle_state_age_ms: 250,
            max_estimate_age_ms: 300,
            max_setpoint_age_ms: 500,
            heartbeat_timeout_ms: 3000,
            timesync_max_rtt_ms: 50,
            stamp_clock: StampClock::Companion,
            target_size_m: Some([0.215, 0.2794]),
        }
    }
}

/// Why a configuration was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// `rate_hz` outside 10..=50 or not finite.
    #[error("rate_hz = {0} is outside 10..=50 Hz")]
    Rate(f64),
    /// A system id of 0 is the broadcast address, not a sender.
    #[error("system_id 0 is the broadcast id, not a sender")]
    SystemId,
    /// A component id of 0 is the broadcast address, not a sender.
    #[error("component_id 0 is the broadcast id, not a sender")]
    ComponentId,
    /// A geometric parameter is NaN, infinite or absurdly large (|v| > 100 m).
    #[error("{0} must be finite and within 100 m")]
    Geometry(&'static str),
    /// A duration is 0 or more than a minute.
    #[error("{0} must be within 1..=60000 ms")]
    Duration(&'static str),
    /// Offboard setpoints are a PX4 feature here.
    #[error("offboard_setpoints needs profile = \"px4\"")]
    OffboardNeedsPx4,
}

fn finite_within(v: &[f64], limit: f64) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= limit)
}

impl LinkConfig {
    /// Checks every field; a [`crate::Link`] is only built from a valid config.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.rate_hz.is_finite() && (10.0..=50.0).contains(&self.rate_hz)) {
            return Err(ConfigError::Rate(self.rate_hz));
        }
        if self.system_id == 0 {
            return Err(ConfigError::SystemId);
        }
        if self.component_id == 0 {
            return Err(ConfigError::ComponentId);
        }
        if !finite_within(&self.landing_point_t, 100.0) {
            return Err(ConfigError::Geometry("landing_point_t"));
        }
        if !finite_within(&self.mount_t_bc_frd, 100.0) {
            return Err(ConfigError::Geometry("mount_t_bc_frd"));
        }
        if let Some(size) = self.target_size_m {
            if !finite_within(&size, 100.0) || size.iter().any(|s| *s <= 0.0) {
                return Err(ConfigError::Geometry("target_size_m"));
            }
        }
        for (name, ms) in [
            ("max_vehicle_state_age_ms", self.max_vehicle_state_age_ms),
            ("max_estimate_age_ms", self.max_estimate_age_ms),
            ("max_setpoint_age_ms", self.max_setpoint_age_ms),
            ("heartbeat_timeout_ms", self.heartbeat_timeout_ms),
            ("timesync_max_rtt_ms", self.timesync_max_rtt_ms),
        ] {
            if !(1..=60_000).contains(&ms) {
                return Err(ConfigError::Duration(name));
            }
        }
        if self.offboard_setpoints && self.profile != Profile::Px4 {
            return Err(ConfigError::OffboardNeedsPx4);
        }
        Ok(())
    }

    /// The send period, ns (valid configs only: 20 ms..=100 ms).
    pub(crate) fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz.clamp(10.0, 50.0)) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid() {
        assert_eq!(LinkConfig::default().validate(), Ok(()));
    }

    #[test]
    fn toml_parses_and_rejects_unknown_keys() {
        let cfg: LinkConfig = toml::from_str(
            "profile = \"ardupilot\"\nrate_hz = 30.0\nposition_estimate = \"odometry\"\n",
        )
        .unwrap();
        assert_eq!(cfg.profile, Profile::ArduPilot);
        assert_eq!(cfg.position_estimate, EstimateMessage::Odometry);
        assert_eq!(cfg.rate_hz, 30.0);
        assert_eq!(cfg.system_id, 1);
        assert!(toml::from_str::<LinkConfig>("rate = 30.0\n").is_err());
        assert!(toml::from_str::<LinkConfig>("profile = \"apm\"\n").is_err());
    }

    #[test]
    fn rates_outside_10_to_50_are_refused() {
        for (rate, ok) in [
            (9.99, false),
            (10.0, true),
            (50.0, true),
            (50.01, false),
            (f64::NAN, false),
            (f64::INFINITY, false),
        ] {
            let cfg = LinkConfig {
                rate_hz: rate,
                ..LinkConfig::default()
            };
            assert_eq!(cfg.validate().is_ok(), ok, "rate {rate}");
        }
    }

    #[test]
    fn bad_fields_are_refused() {
        let base = LinkConfig::default();
        let cases = [
            LinkConfig {
                system_id: 0,
                ..base.clone()
            },
            LinkConfig {
                component_id: 0,
                ..base.clone()
            },
            LinkConfig {
                landing_point_t: [f64::NAN, 0.0, 0.0],
                ..base.clone()
            },
            LinkConfig {
                mount_t_bc_frd: [0.0, 1e9, 0.0],
                ..base.clone()
            },
            LinkConfig {
                max_vehicle_state_age_ms: 0,
                ..base.clone()
            },
            LinkConfig {
                target_size_m: Some([0.0, 0.2]),
                ..base.clone()
            },
            LinkConfig {
                profile: Profile::ArduPilot,
                offboard_setpoints: true,
                ..base.clone()
            },
        ];
        for cfg in cases {
            assert!(cfg.validate().is_err(), "{cfg:?}");
        }
    }
}
