//! The launcher's own view of the set: every pose and reference, for the summary.

use std::collections::HashMap;

use shm_config::bus::{Bus, MessageSubscriber};
use shm_config::{ControlCommand, ControlMode, Inlet, PoseMsg, ReferencePose};

pub struct Collector {
    poses_sub: MessageSubscriber<PoseMsg>,
    refs_sub: MessageSubscriber<ReferencePose>,
    commands: Inlet<ControlCommand>,
    pub poses: Vec<PoseMsg>,
    /// Reference poses by time (truth is published at the frame's capture time).
    pub references: HashMap<u64, ReferencePose>,
    /// (pose's frame sequence, command time) of every command made from a new pose,
    /// to join with the poses (the summary's command latencies).
    pub first_commands: Vec<(u64, u64)>,
    /// The controller's mode changes: (command time, mode).
    pub modes: Vec<(u64, ControlMode)>,
    last_pose_capture_ns: u64,
}

impl Collector {
    pub fn new(bus: &Bus) -> anyhow::Result<Self> {
        let poses_sub = bus
            .poses()?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("subscribing to poses: {e:?}"))?;
        let refs_sub = bus
            .references()?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("subscribing to references: {e:?}"))?;
        Ok(Self {
            poses_sub,
            refs_sub,
            commands: Inlet::new(bus, &bus.controls()?, None)?,
            poses: Vec::new(),
            references: HashMap::new(),
            first_commands: Vec::new(),
            modes: Vec::new(),
            last_pose_capture_ns: 0,
        })
    }

    /// Takes everything queued (called every supervisor tick).
    pub fn drain(&mut self) {
        while let Ok(Some(p)) = self.poses_sub.receive() {
            self.poses.push(*p);
        }
        while let Ok(Some(r)) = self.refs_sub.receive() {
            self.references.insert(r.t_ns, *r);
        }
        let (firsts, modes, last) = (
            &mut self.first_commands,
            &mut self.modes,
            &mut self.last_pose_capture_ns,
        );
        self.commands.drain(|c| {
            // The first command after each new pose: the loop's latency. The ticks
            // between poses reuse the pose and would only count its age.
            if c.pose_capture_ns != 0 && c.pose_capture_ns != *last {
                *last = c.pose_capture_ns;
                firsts.push((c.pose_sequence, c.t_ns));
            }
            if let Some(m) = c.mode() {
                if modes.last().is_none_or(|(_, prev)| *prev != m) {
                    modes.push((c.t_ns, m));
                }
            }
        });
    }
}
