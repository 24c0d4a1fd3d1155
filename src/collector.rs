//! The launcher's own view of the set: the poses, references and commands, taken
//! every tick and accumulated for the summary as they arrive (see [`tally`]), so
//! that its memory stays bounded however long the set runs.

pub mod tally;

use shm_config::bus::{Bus, MessageSubscriber};
use shm_config::{ControlCommand, Inlet, PoseMsg, ReferencePose};

use tally::Tally;

pub struct Collector {
    poses_sub: MessageSubscriber<PoseMsg>,
    refs_sub: MessageSubscriber<ReferencePose>,
    commands: Inlet<ControlCommand>,
    pub tally: Tally,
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
            tally: Tally::new(),
        })
    }

    /// Takes everything queued (called every supervisor tick). The references first:
    /// truth is published at the frame's capture time, before the pose, so most
    /// poses find theirs already there. Commands last, after the poses they use.
    pub fn drain(&mut self) {
        while let Ok(Some(r)) = self.refs_sub.receive() {
            self.tally.reference(&r);
        }
        while let Ok(Some(p)) = self.poses_sub.receive() {
            self.tally.pose(&p);
        }
        let tally = &mut self.tally;
        self.commands.drain(|c| tally.command(&c));
    }
}
