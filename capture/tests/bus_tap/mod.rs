//! A test's view of one process set: a private prefix, subscribers to its frames and
//! references, and the guard that removes its shared-memory files afterwards.

use std::time::{Duration, Instant};

use shm_config::bus::{FrameSubscriber, MessageSubscriber};
use shm_config::{Bus, FrameHeader, LeftoverGuard, Prefix, ReferencePose, ServiceLimits};

/// Frames as received: header and payload bytes.
pub type Frames = Vec<(FrameHeader, Vec<u8>)>;

/// Subscribed to a fresh process set. Fields drop in order: ports, node, then the
/// guard removes what is left in /dev/shm.
pub struct Tap {
    pub frames: FrameSubscriber,
    pub refs: MessageSubscriber<ReferencePose>,
    _bus: Bus,
    pub prefix: Prefix,
    _guard: LeftoverGuard,
}

/// A prefix named after `tag`, this process and the clock: parallel tests never meet.
pub fn fresh_prefix(tag: &str) -> Prefix {
    let n = shm_config::monotonic_ns() % 1_000_000;
    Prefix::new(&format!("cap{tag}{}{n}", std::process::id())).unwrap()
}

impl Tap {
    /// Subscribed to a fresh set (see [`fresh_prefix`]).
    pub fn new(tag: &str) -> Self {
        let prefix = fresh_prefix(tag);
        let guard = LeftoverGuard(prefix.clone());
        let bus = Bus::new(&prefix, &ServiceLimits::default(), "test").unwrap();
        let frames = bus.frame_subscriber(&bus.frames().unwrap()).unwrap();
        let refs = bus
            .references()
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        Self {
            frames,
            refs,
            _bus: bus,
            prefix,
            _guard: guard,
        }
    }

    /// Collects until `n` frames arrived or `limit` passed, with every reference.
    pub fn collect(&self, n: usize, limit: Duration) -> (Frames, Vec<ReferencePose>) {
        let (mut got, mut references) = (Vec::new(), Vec::new());
        let until = Instant::now() + limit;
        while got.len() < n && Instant::now() < until {
            while let Ok(Some(s)) = self.frames.receive() {
                got.push((*s.user_header(), s.payload().to_vec()));
            }
            self.drain_references(&mut references);
            std::thread::sleep(Duration::from_millis(1));
        }
        (got, references)
    }

    /// Appends the references queued now.
    pub fn drain_references(&self, into: &mut Vec<ReferencePose>) {
        while let Ok(Some(r)) = self.refs.receive() {
            into.push(*r);
        }
    }
}
