//! The link state machine: bytes and estimates in, datagrams out, time as an argument.
//!
//! The caller owns the socket (UDP datagrams or a serial stream) and the clock; it
//! hands over what arrived with [`Link::receive`] / [`Link::receive_stream`], gives the
//! estimator's poses and the controller's setpoints as they come, and calls
//! [`Link::poll`] often (every few ms, or at least at twice `rate_hz`) for what to send.

use mavlink::dialects::common::{MavAutopilot, MavFrame, MavMessage};
use nalgebra::{Point3, Vector3};

use crate::config::{EstimateMessage, LinkConfig, Profile, StampClock};
use crate::estimate::{Estimate, Setpoint};
use crate::framing::{Deframer, ParseCounts, Received};
use crate::geometry::{
    body_in_target, body_in_vision, target_in_body, target_in_camera, target_in_ned, vision_sigmas,
};
use crate::outgoing::{self, Encoder, TargetFix};
use crate::timesync::{clock_i64, TimeSync, TimesyncCounts};
use crate::vehicle::{HeartbeatInfo, VehicleCounts, VehicleGap, VehicleState};
use crate::ConfigError;

const SECOND_NS: u64 = 1_000_000_000;
const MS_NS: u64 = 1_000_000;
/// TIMESYNC answers waiting for the next poll; a flood beyond this is dropped.
const MAX_PENDING_REPLIES: usize = 8;

/// What was sent and what was not, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SendCounts {
    /// HEARTBEATs sent.
    pub heartbeats: u64,
    /// TIMESYNC requests sent.
    pub timesync_requests: u64,
    /// TIMESYNC answers sent.
    pub timesync_answers: u64,
    /// TIMESYNC answers dropped because requests came faster than polls.
    pub timesync_answers_dropped: u64,
    /// LANDING_TARGETs sent.
    pub landing_targets: u64,
    /// VISION_POSITION_ESTIMATE / ODOMETRY sent.
    pub pose_estimates: u64,
    /// SET_POSITION_TARGET_LOCAL_NED sent.
    pub setpoints: u64,
    /// Estimates replaced by a newer one before their send slot (rate limiting).
    pub estimates_superseded: u64,
    /// Estimates given out of capture-time order, ignored.
    pub estimates_out_of_order: u64,
    /// Estimates older than `max_estimate_age_ms` at their send slot, not sent.
    pub estimates_stale: u64,
    /// PX4 landing targets / setpoints not sent: no LOCAL_POSITION_NED or ATTITUDE yet.
    pub no_vehicle_state: u64,
    /// PX4 landing targets / setpoints not sent: vehicle state older than allowed.
    pub stale_vehicle_state: u64,
}

/// A snapshot of the link for the operator and the logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkStatus {
    /// The autopilot's last heartbeat (`lost` after the timeout).
    pub autopilot: Option<HeartbeatInfo>,
    /// Autopilot clock minus ours, ns, from TIMESYNC.
    pub offset_ns: Option<i64>,
    /// Input framing.
    pub parse: ParseCounts,
    /// Autopilot messages taken or refused.
    pub vehicle: VehicleCounts,
    /// TIMESYNC exchange.
    pub timesync: TimesyncCounts,
    /// Output.
    pub sent: SendCounts,
}

/// Sends at `period` from the last due time, without bursts after a gap.
#[derive(Debug, Clone, Copy)]
struct Schedule {
    period_ns: u64,
    due_ns: Option<u64>,
}

impl Schedule {
    fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            due_ns: None,
        }
    }

    fn is_due(&self, now_ns: u64) -> bool {
        self.due_ns.is_none_or(|due| now_ns >= due)
    }

    fn sent(&mut self, now_ns: u64) {
        let next = match self.due_ns {
            Some(due) if now_ns.saturating_sub(due) < self.period_ns => due + self.period_ns,
            _ => now_ns.saturating_add(self.period_ns),
        };
        self.due_ns = Some(next);
    }
}

/// The MAVLink link to one autopilot.
#[derive(Debug)]
pub struct Link {
    cfg: LinkConfig,
    landing_t: Vector3<f64>,
    t_bc: Vector3<f64>,
    deframer: Deframer,
    scratch: Vec<Received>,
    vehicle: VehicleState,
    timesync: TimeSync,
    encoder: Encoder,
    estimate: Option<Estimate>,
    estimate_unsent: bool,
    setpoint: Option<Setpoint>,
    replies: Vec<MavMessage>,
    heartbeat_at: Schedule,
    timesync_at: Schedule,
    stream_at: Schedule,
    sent: SendCounts,
}

impl Link {
    /// A link from a validated config.
    pub fn new(cfg: LinkConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            landing_t: Vector3::from(cfg.landing_point_t),
            t_bc: Vector3::from(cfg.mount_t_bc_frd),
            deframer: Deframer::new(),
            scratch: Vec::new(),
            vehicle: VehicleState::new(),
            timesync: TimeSync::new(cfg.timesync_max_rtt_ms * MS_NS),
            encoder: Encoder::new(cfg.system_id, cfg.component_id),
            estimate: None,
            estimate_unsent: false,
            setpoint: None,
            replies: Vec::new(),
            heartbeat_at: Schedule::new(SECOND_NS),
            timesync_at: Schedule::new(SECOND_NS),
            stream_at: Schedule::new(cfg.period_ns()),
            sent: SendCounts::default(),
            cfg,
        })
    }

    /// The config in use.
    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Takes one received datagram (a frame cut by its end counts as truncated);
    /// returns the number of messages decoded from it.
    pub fn receive(&mut self, bytes: &[u8], now_ns: u64) -> usize {
        let mut scratch = std::mem::take(&mut self.scratch);
        self.deframer.push_datagram(bytes, |r| scratch.push(r));
        self.take_all(&mut scratch, now_ns)
    }

    /// Takes a chunk of a byte stream (serial); a partial frame waits for the next chunk.
    pub fn receive_stream(&mut self, bytes: &[u8], now_ns: u64) -> usize {
        let mut scratch = std::mem::take(&mut self.scratch);
        self.deframer.push_stream(bytes, |r| scratch.push(r));
        self.take_all(&mut scratch, now_ns)
    }

    fn take_all(&mut self, scratch: &mut Vec<Received>, now_ns: u64) -> usize {
        let n = scratch.len();
        for r in scratch.drain(..) {
            self.take(r, now_ns);
        }
        self.scratch = std::mem::take(scratch);
        n
    }

    fn take(&mut self, r: Received, now_ns: u64) {
        let sys = u8::try_from(r.header.system_id).unwrap_or(0);
        let comp = r.header.component_id;
        if sys != self.cfg.target_system
            || (self.cfg.target_component != 0 && comp != self.cfg.target_component)
        {
            self.vehicle.note_foreign();
            return;
        }
        match &r.message {
            MavMessage::HEARTBEAT(hb) if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID => {
                self.vehicle.on_heartbeat(sys, comp, hb, now_ns);
            }
            MavMessage::LOCAL_POSITION_NED(lp) => self.vehicle.on_local_position(lp, now_ns),
            MavMessage::ATTITUDE(att) => self.vehicle.on_attitude(att, now_ns),
            MavMessage::TIMESYNC(ts) => {
                let for_us = (ts.target_system == 0 || ts.target_system == self.cfg.system_id)
                    && (ts.target_component == 0 || ts.target_component == self.cfg.component_id);
                if ts.tc1 == 0 {
                    if !for_us {
                        return;
                    }
                    if self.replies.len() >= MAX_PENDING_REPLIES {
                        self.sent.timesync_answers_dropped += 1;
                        return;
                    }
                    // tc1 = 0 would read as a request; our clock is never 0 ns in practice.
                    let tc1 = clock_i64(now_ns).max(1);
                    self.replies
                        .push(outgoing::timesync(tc1, ts.ts1, sys, comp));
                    self.timesync.note_answered();
                } else if for_us {
                    self.timesync.on_reply(ts.tc1, ts.ts1, now_ns);
                } else {
                    self.timesync.note_unmatched();
                }
            }
            _ => {}
        }
    }

    /// Gives the estimator's newest pose; only the newest is sent at each slot.
    pub fn on_estimate(&mut self, est: &Estimate) {
        if let Some(old) = &self.estimate {
            if est.capture_ns() < old.capture_ns() {
                self.sent.estimates_out_of_order += 1;
                return;
            }
            if self.estimate_unsent {
                self.sent.estimates_superseded += 1;
            }
        }
        self.estimate = Some(*est);
        self.estimate_unsent = true;
    }

    /// Gives the controller's setpoint (PX4 offboard); streamed until it is older than
    /// `max_setpoint_age_ms`.
    pub fn on_setpoint(&mut self, sp: &Setpoint) {
        self.setpoint = Some(*sp);
    }

    /// Appends the datagrams to send now (one MAVLink frame each) to `out`.
    pub fn poll(&mut self, now_ns: u64, out: &mut Vec<Vec<u8>>) {
        for reply in std::mem::take(&mut self.replies) {
            out.push(self.encoder.encode(&reply));
            self.sent.timesync_answers += 1;
        }
        if self.heartbeat_at.is_due(now_ns) {
            out.push(self.encoder.encode(&outgoing::heartbeat()));
            self.sent.heartbeats += 1;
            self.heartbeat_at.sent(now_ns);
        }
        if self.timesync_at.is_due(now_ns) {
            let ts1 = self.timesync.request(now_ns);
            let msg = outgoing::timesync(0, ts1, self.cfg.target_system, self.cfg.target_component);
            out.push(self.encoder.encode(&msg));
            self.sent.timesync_requests += 1;
            self.timesync_at.sent(now_ns);
        }
        if self.stream_at.is_due(now_ns) {
            let before = out.len();
            self.stream(now_ns, out);
            if out.len() > before {
                self.stream_at.sent(now_ns);
            }
        }
    }

    /// Landing target, pose estimate and setpoint for one send slot.
    fn stream(&mut self, now_ns: u64, out: &mut Vec<Vec<u8>>) {
        let max_est_age = self.cfg.max_estimate_age_ms * MS_NS;
        let fresh = self
            .estimate
            .filter(|e| now_ns.saturating_sub(e.capture_ns()) <= max_est_age);
        if self.estimate_unsent {
            self.estimate_unsent = false;
            match fresh {
                Some(est) => self.send_estimate(&est, now_ns, out),
                None => self.sent.estimates_stale += 1,
            }
        }
        if let (true, Some(est), Some(sp)) = (self.cfg.offboard_setpoints, fresh, self.setpoint) {
            if now_ns.saturating_sub(sp.given_ns()) <= self.cfg.max_setpoint_age_ms * MS_NS {
                self.send_setpoint(&est, &sp, now_ns, out);
            }
        }
    }

    fn send_estimate(&mut self, est: &Estimate, now_ns: u64, out: &mut Vec<Vec<u8>>) {
        let x_tb = body_in_target(est, &self.t_bc);
        let usec = self.stamp_usec(est.capture_ns());
        let fix = TargetFix {
            time_usec: usec,
            in_camera: target_in_camera(est, &self.landing_t),
            in_body: target_in_body(est, &self.landing_t, &self.t_bc),
            size_m: self.cfg.target_size_m,
        };
        let target = match self.cfg.profile {
            Profile::ArduPilot => Some(outgoing::landing_target(
                &fix,
                MavFrame::MAV_FRAME_BODY_FRD,
                &fix.in_body,
                &x_tb.rotation.inverse(),
            )),
            Profile::Px4 => match self.vehicle_at(est.capture_ns(), now_ns) {
                Some(x_nb) => {
                    let p_ned = x_nb * Point3::from(fix.in_body);
                    let q_nt = target_in_ned(&x_nb, &x_tb).rotation;
                    Some(outgoing::landing_target(
                        &fix,
                        MavFrame::MAV_FRAME_LOCAL_NED,
                        &p_ned.coords,
                        &q_nt,
                    ))
                }
                None => None,
            },
        };
        if let Some(msg) = target {
            out.push(self.encoder.encode(&msg));
            self.sent.landing_targets += 1;
        }
        let x_vb = body_in_vision(&x_tb);
        let sigma_v = vision_sigmas(&est.sigma());
        let pose = match self.cfg.position_estimate {
            EstimateMessage::VisionPositionEstimate => {
                Some(outgoing::vision_position_estimate(usec, &x_vb, &sigma_v))
            }
            EstimateMessage::Odometry => Some(outgoing::odometry(usec, &x_vb, &sigma_v)),
            EstimateMessage::None => None,
        };
        if let Some(msg) = pose {
            out.push(self.encoder.encode(&msg));
            self.sent.pose_estimates += 1;
        }
    }

    fn send_setpoint(
        &mut self,
        est: &Estimate,
        sp: &Setpoint,
        now_ns: u64,
        out: &mut Vec<Vec<u8>>,
    ) {
        let Some(x_nb) = self.vehicle_at(est.capture_ns(), now_ns) else {
            return;
        };
        let x_nt = target_in_ned(&x_nb, &body_in_target(est, &self.t_bc));
        let p_ned = x_nt * Point3::from(sp.position_t());
        let boot_ms = self.autopilot_ns(now_ns) / MS_NS;
        // time_boot_ms is a u32 that wraps after 49.7 days, as the autopilot's own does.
        let msg = outgoing::position_setpoint(
            boot_ms as u32,
            &p_ned.coords,
            self.cfg.target_system,
            self.cfg.target_component,
        );
        out.push(self.encoder.encode(&msg));
        self.sent.setpoints += 1;
    }

    /// The vehicle pose in local NED near `at_ns`, counting why when there is none.
    fn vehicle_at(&mut self, at_ns: u64, now_ns: u64) -> Option<nalgebra::Isometry3<f64>> {
        let max_age = self.cfg.max_vehicle_state_age_ms * MS_NS;
        match self.vehicle.body_in_ned(at_ns, now_ns, max_age) {
            Ok(x) => Some(x),
            Err(VehicleGap::Missing) => {
                self.sent.no_vehicle_state += 1;
                None
            }
            Err(VehicleGap::Stale) => {
                self.sent.stale_vehicle_state += 1;
                None
            }
        }
    }

    /// Our time on the autopilot's clock when the offset is known, else ours.
    fn autopilot_ns(&self, ours_ns: u64) -> u64 {
        match self.timesync.offset_ns() {
            Some(offset) => {
                u64::try_from(i128::from(ours_ns) + i128::from(offset)).unwrap_or(ours_ns)
            }
            None => ours_ns,
        }
    }

    /// The outgoing stamp of a capture time, µs, in the configured clock.
    fn stamp_usec(&self, capture_ns: u64) -> u64 {
        match self.cfg.stamp_clock {
            StampClock::Companion => capture_ns / 1000,
            StampClock::Autopilot => self.autopilot_ns(capture_ns) / 1000,
        }
    }

    /// Autopilot clock minus ours, ns, once TIMESYNC has a reply.
    pub fn offset_ns(&self) -> Option<i64> {
        self.timesync.offset_ns()
    }

    /// The link's state as of `now_ns`.
    pub fn status(&self, now_ns: u64) -> LinkStatus {
        LinkStatus {
            autopilot: self
                .vehicle
                .heartbeat(now_ns, self.cfg.heartbeat_timeout_ms * MS_NS),
            offset_ns: self.timesync.offset_ns(),
            parse: self.deframer.counts(),
            vehicle: self.vehicle.counts(),
            timesync: self.timesync.counts(),
            sent: self.sent,
        }
    }
}
