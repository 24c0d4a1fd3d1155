//! The `controller` process: the landing controller on the process set.
//!
//! It sleeps in a WaitSet on the pose, reference and carrier events and on a tick at
//! `controller.rate_hz`. A pose is fused the moment it arrives and a command goes out
//! at once (the capture-to-command latency is then the estimator's plus microseconds);
//! the tick keeps commands flowing when no pose comes (target lost, refused frames),
//! which is when the controller must hold and climb rather than fall silent.

use std::collections::VecDeque;
use std::time::Duration;

use anyhow::Context;
use controller::Controller;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use nalgebra::Vector3;
use shm_config::bus::Ipc;
use shm_config::{
    monotonic_ns, Bus, ControlCommand, Inlet, Outlet, PoseMsg, Prefix, ReferencePose, SystemConfig,
};

use crate::autopilot::AutopilotLink;
use crate::convert;

/// What a run did, for the exit line.
#[derive(Debug, Default, Clone, Copy)]
pub struct Stats {
    pub poses: u64,
    pub valid: u64,
    pub references: u64,
    pub commands: u64,
    pub carrier_reports: u64,
    pub carrier_refused: u64,
}

/// Runs until SIGINT/SIGTERM.
pub fn run(cfg: &SystemConfig, prefix: &Prefix) -> anyhow::Result<Stats> {
    let c = &cfg.controller;
    let mut law = Controller::new(c.law).context("the control law")?;
    let mut link = match &c.mavlink {
        Some(m) => Some(AutopilotLink::open(m)?),
        None => None,
    };
    let bus = Bus::new(prefix, &cfg.services, "controller").context("opening the bus")?;
    let names = bus.names().clone();
    let poses: Inlet<PoseMsg> = Inlet::new(&bus, &bus.poses()?, Some(&names.poses_event))?;
    let refs: Inlet<ReferencePose> =
        Inlet::new(&bus, &bus.references()?, Some(&names.reference_event))?;
    let carrier: Inlet<ReferencePose> =
        Inlet::new(&bus, &bus.carrier()?, Some(&names.carrier_event))?;
    let mut out: Outlet<ControlCommand> =
        Outlet::new(&bus, &bus.controls()?, &names.control_event)?;

    let waitset = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| anyhow::anyhow!("creating the WaitSet: {e:?}"))?;
    let attach = |e| anyhow::anyhow!("attaching to the WaitSet: {e:?}");
    let mut guards = Vec::new();
    for l in [poses.listener(), refs.listener(), carrier.listener()]
        .into_iter()
        .flatten()
    {
        guards.push(waitset.attach_notification(l).map_err(attach)?);
    }
    // Held poses are released on the tick: a fine one when latency is added.
    let added_ns = (c.added_latency_ms * 1e6) as u64;
    let mut tick = Duration::from_secs_f64(1.0 / c.rate_hz);
    if added_ns > 0 {
        tick = tick.min(Duration::from_millis(2));
    }
    let _tick = waitset.attach_interval(tick).map_err(attach)?;
    let mut held: VecDeque<(u64, PoseMsg)> = VecDeque::new();

    let mut stats = Stats::default();
    let mut sequence = 0u64;
    let mut pose_sequence = 0u64;
    // The capture stamp of the newest estimator pose: what a command "came from" for
    // the latency (the law's own stamp also counts references, which are not frames).
    let mut pose_capture_ns = 0u64;
    eprintln!(
        "controller: {:?} plan to ({:.4}, {:.4}, {:.3}) in T, {} Hz{}",
        c.law.plan.kind,
        c.law.plan.setpoint[0],
        c.law.plan.setpoint[1],
        c.law.plan.setpoint[2],
        c.rate_hz,
        if link.is_some() { ", MAVLink on" } else { "" }
    );
    loop {
        let woke = waitset
            .wait_and_process_once(|_| CallbackProgression::Continue)
            .map_err(|e| anyhow::anyhow!("waiting: {e:?}"))?;
        // Only a termination request stops the controller: SIGCONT and the like wake
        // the WaitSet as an interrupt, and a vehicle in the air needs its commands.
        if matches!(woke, WaitSetRunResult::TerminationRequest) {
            break;
        }
        if c.use_reference {
            refs.drain(|r| {
                if let Some(m) = convert::reference(&r) {
                    law.on_reference(&m);
                    stats.references += 1;
                }
            });
        }
        if let Some(state) = carrier.newest() {
            stats.carrier_reports += 1;
            if let Some(v) = state.velocity() {
                if law.on_carrier(state.t_ns, Vector3::from(v)).is_err() {
                    stats.carrier_refused += 1;
                }
            }
        }
        poses.drain(|p| held.push_back((monotonic_ns() + added_ns, p)));
        while let Some((_, p)) = held.pop_front_if(|(due, _)| *due <= monotonic_ns()) {
            stats.poses += 1;
            pose_sequence = p.frame_sequence;
            pose_capture_ns = p.capture_ns;
            match convert::vision(&p) {
                Some(m) => {
                    stats.valid += 1;
                    law.on_pose(&m);
                    if let Some(link) = link.as_mut() {
                        link.on_pose(&p);
                    }
                }
                None => law.on_refused(p.capture_ns),
            }
        }
        let now = monotonic_ns();
        let command = law.step(now);
        let mut msg = convert::command_msg(&command, sequence, pose_sequence, now);
        msg.pose_capture_ns = pose_capture_ns;
        msg.publish_ns = monotonic_ns();
        if out.send(msg) {
            sequence += 1;
            stats.commands += 1;
        }
        if let Some(link) = link.as_mut() {
            link.service(monotonic_ns());
        }
    }
    Ok(stats)
}
