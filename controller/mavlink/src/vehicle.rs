//! What we know about the autopilot: its heartbeat, and its recent local position and
//! attitude, stamped with our receive time.
//!
//! The PX4 conversions need the vehicle pose at the estimate's capture time; the
//! autopilot's samples are kept in short histories and the one received nearest to
//! that time is used (receive time is the autopilot's sample time plus the link's
//! latency, a few ms on a wired or UDP link).

use mavlink::dialects::common::{
    MavAutopilot, MavModeFlag, MavState, MavType, ATTITUDE_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::geometry::ned_from_frd;

/// Samples kept per history (at 50 Hz streams, 640 ms).
const HISTORY: usize = 32;

/// The autopilot's last HEARTBEAT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeartbeatInfo {
    /// Its system id.
    pub system_id: u8,
    /// Its component id.
    pub component_id: u8,
    /// Firmware family.
    pub autopilot: MavAutopilot,
    /// Vehicle type.
    pub vehicle_type: MavType,
    /// MAV_MODE_FLAG_SAFETY_ARMED is set.
    pub armed: bool,
    /// Firmware-specific flight mode.
    pub custom_mode: u32,
    /// MAV_STATE.
    pub system_status: MavState,
    /// Our receive time, ns.
    pub received_ns: u64,
    /// No heartbeat within the configured timeout (3 s by default) before the status time.
    pub lost: bool,
}

/// A fixed-size history of samples by receive time.
#[derive(Debug, Clone)]
struct History<T: Copy> {
    samples: [Option<(u64, T)>; HISTORY],
    next: usize,
}

impl<T: Copy> History<T> {
    fn new() -> Self {
        Self {
            samples: [None; HISTORY],
            next: 0,
        }
    }

    fn push(&mut self, received_ns: u64, value: T) {
        self.samples[self.next] = Some((received_ns, value));
        self.next = (self.next + 1) % HISTORY;
    }

    /// The sample received nearest to `at_ns`.
    fn nearest(&self, at_ns: u64) -> Option<(u64, T)> {
        self.samples
            .iter()
            .flatten()
            .min_by_key(|(t, _)| t.abs_diff(at_ns))
            .copied()
    }

    /// Receive time of the newest sample.
    fn newest_ns(&self) -> Option<u64> {
        self.samples.iter().flatten().map(|(t, _)| *t).max()
    }
}

/// Why a vehicle pose was not available.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleGap {
    /// LOCAL_POSITION_NED or ATTITUDE never received.
    Missing,
    /// The newest is older than the allowed age.
    Stale,
}

/// Counters of vehicle-state messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VehicleCounts {
    /// HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE taken from the autopilot.
    pub taken: u64,
    /// Messages from systems or components other than the configured autopilot.
    pub foreign: u64,
    /// LOCAL_POSITION_NED / ATTITUDE with NaN or infinite fields, dropped.
    pub non_finite: u64,
}

/// The autopilot's state as received.
#[derive(Debug, Clone)]
pub struct VehicleState {
    heartbeat: Option<HeartbeatInfo>,
    position: History<Vector3<f64>>,
    attitude: History<UnitQuaternion<f64>>,
    counts: VehicleCounts,
}

impl VehicleState {
    /// Nothing received yet.
    pub fn new() -> Self {
        Self {
            heartbeat: None,
            position: History::new(),
            attitude: History::new(),
            counts: VehicleCounts::default(),
        }
    }

    /// Counters.
    pub fn counts(&self) -> VehicleCounts {
        self.counts
    }

    /// Notes a message from a system other than the autopilot.
    pub fn note_foreign(&mut self) {
        self.counts.foreign += 1;
    }

    /// Takes the autopilot's HEARTBEAT.
    pub fn on_heartbeat(&mut self, sys: u8, comp: u8, hb: &HEARTBEAT_DATA, now_ns: u64) {
        self.counts.taken += 1;
        self.heartbeat = Some(HeartbeatInfo {
            system_id: sys,
            component_id: comp,
            autopilot: hb.autopilot,
            vehicle_type: hb.mavtype,
            armed: hb
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
            custom_mode: hb.custom_mode,
            system_status: hb.system_status,
            received_ns: now_ns,
            lost: false,
        });
    }

    /// Takes LOCAL_POSITION_NED (position only; velocity is not used).
    pub fn on_local_position(&mut self, lp: &LOCAL_POSITION_NED_DATA, now_ns: u64) {
        let p = Vector3::new(f64::from(lp.x), f64::from(lp.y), f64::from(lp.z));
        if p.iter().all(|v| v.is_finite()) {
            self.counts.taken += 1;
            self.position.push(now_ns, p);
        } else {
            self.counts.non_finite += 1;
        }
    }

    /// Takes ATTITUDE (roll, pitch, yaw of FRD in local NED).
    pub fn on_attitude(&mut self, att: &ATTITUDE_DATA, now_ns: u64) {
        let (r, p, y) = (
            f64::from(att.roll),
            f64::from(att.pitch),
            f64::from(att.yaw),
        );
        if r.is_finite() && p.is_finite() && y.is_finite() {
            self.counts.taken += 1;
            self.attitude.push(now_ns, ned_from_frd(r, p, y));
        } else {
            self.counts.non_finite += 1;
        }
    }

    /// The heartbeat as of `now_ns`, with `lost` set after `timeout_ns` of silence.
    pub fn heartbeat(&self, now_ns: u64, timeout_ns: u64) -> Option<HeartbeatInfo> {
        self.heartbeat.map(|mut hb| {
            hb.lost = now_ns.saturating_sub(hb.received_ns) > timeout_ns;
            hb
        })
    }

    /// The body pose in local NED nearest to `at_ns`, provided both the position and
    /// the attitude histories have a sample no older than `max_age_ns` at `now_ns`.
    pub fn body_in_ned(
        &self,
        at_ns: u64,
        now_ns: u64,
        max_age_ns: u64,
    ) -> Result<Isometry3<f64>, VehicleGap> {
        let (Some(p_new), Some(a_new)) = (self.position.newest_ns(), self.attitude.newest_ns())
        else {
            return Err(VehicleGap::Missing);
        };
        if now_ns.saturating_sub(p_new.min(a_new)) > max_age_ns {
            return Err(VehicleGap::Stale);
        }
        let (Some((_, p)), Some((_, q))) =
            (self.position.nearest(at_ns), self.attitude.nearest(at_ns))
        else {
            return Err(VehicleGap::Missing);
        };
        Ok(Isometry3::from_parts(Translation3::from(p), q))
    }
}

impl Default for VehicleState {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lp(x: f32) -> LOCAL_POSITION_NED_DATA {
        LOCAL_POSITION_NED_DATA {
            x,
            ..LOCAL_POSITION_NED_DATA::default()
        }
    }

    #[test]
    fn nearest_sample_to_capture_time_is_used() {
        let mut v = VehicleState::new();
        for k in 0..10u64 {
            v.on_local_position(&lp(k as f32), k * 10_000_000);
            v.on_attitude(&ATTITUDE_DATA::default(), k * 10_000_000);
        }
        let pose = v.body_in_ned(31_000_000, 95_000_000, 50_000_000).unwrap();
        assert_eq!(pose.translation.vector.x, 3.0);
    }

    #[test]
    fn missing_and_stale_state_is_refused() {
        let mut v = VehicleState::new();
        assert_eq!(v.body_in_ned(0, 0, 1), Err(VehicleGap::Missing));
        v.on_local_position(&lp(1.0), 0);
        assert_eq!(v.body_in_ned(0, 0, 1), Err(VehicleGap::Missing));
        v.on_attitude(&ATTITUDE_DATA::default(), 0);
        assert!(v.body_in_ned(0, 100, 100).is_ok());
        assert_eq!(v.body_in_ned(0, 101, 100), Err(VehicleGap::Stale));
    }

    #[test]
    fn non_finite_state_is_dropped() {
        let mut v = VehicleState::new();
        v.on_local_position(&lp(f32::NAN), 0);
        v.on_attitude(
            &ATTITUDE_DATA {
                yaw: f32::INFINITY,
                ..ATTITUDE_DATA::default()
            },
            0,
        );
        assert_eq!(v.counts().non_finite, 2);
        assert_eq!(v.body_in_ned(0, 0, 1), Err(VehicleGap::Missing));
    }

    #[test]
    fn heartbeat_is_lost_after_timeout() {
        let mut v = VehicleState::new();
        let hb = HEARTBEAT_DATA {
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            custom_mode: 42,
            ..HEARTBEAT_DATA::default()
        };
        v.on_heartbeat(1, 1, &hb, 1_000);
        let h = v.heartbeat(3_000_001_000, 3_000_000_000).unwrap();
        assert!(h.armed && !h.lost && h.custom_mode == 42);
        assert!(v.heartbeat(3_000_001_001, 3_000_000_000).unwrap().lost);
    }
}
