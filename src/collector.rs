//! The launcher's own view of the set: every pose and reference, for the summary.

use std::collections::HashMap;

use shm_config::bus::{Bus, MessageSubscriber};
use shm_config::{PoseMsg, ReferencePose};

pub struct Collector {
    poses_sub: MessageSubscriber<PoseMsg>,
    refs_sub: MessageSubscriber<ReferencePose>,
    pub poses: Vec<PoseMsg>,
    /// Reference poses by time (truth is published at the frame's capture time).
    pub references: HashMap<u64, ReferencePose>,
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
            poses: Vec::new(),
            references: HashMap::new(),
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
    }
}
