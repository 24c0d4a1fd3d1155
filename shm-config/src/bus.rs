//! Opening the services, identically in every process.
//!
//! iceoryx2 refuses to connect ports whose service was created with other limits,
//! so every process opens every service through these helpers with the QoS of the
//! one [`ServiceLimits`]. The choices, and why:
//! - safe overflow on every service: a full subscriber queue loses its OLDEST sample;
//!   a slow or hung subscriber (a monitor, a recorder) can never block the source;
//! - frames are a `[u8]` slice sized `max_frame_bytes` with static allocation: the
//!   data segment is allocated once at start, never while frames flow;
//! - each data service has an Event service beside it, notified after every send,
//!   so a subscriber sleeps in a WaitSet instead of polling;
//! - every file carries the process set's prefix ([`iceoryx_config`]).

use std::path::PathBuf;

use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::config::ServiceLimits;
use crate::messages::{ControlCommand, FrameHeader, PoseMsg, ReferencePose};
use crate::names::{Prefix, ServiceNames};

/// The iceoryx2 service flavour of the ground station (inter-process, one thread a port).
pub type Ipc = ipc::Service;
pub type FrameService = publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>;
pub type FramePublisher = Publisher<Ipc, [u8], FrameHeader>;
pub type FrameSubscriber = Subscriber<Ipc, [u8], FrameHeader>;
pub type MessageService<T> = publish_subscribe::PortFactory<Ipc, T, ()>;
pub type MessagePublisher<T> = Publisher<Ipc, T, ()>;
pub type MessageSubscriber<T> = Subscriber<Ipc, T, ()>;
pub type EventService = event::PortFactory<Ipc>;
pub type EventListener = Listener<Ipc>;
pub type EventNotifier = Notifier<Ipc>;

/// A failure of the shared-memory layer, with what was being done.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {detail}")]
pub struct BusError {
    pub what: String,
    pub detail: String,
}

fn ctx<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> BusError {
    let what = what.into();
    move |e| BusError {
        what,
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 config of a process set: the global one with the set's file prefix.
pub fn iceoryx_config(prefix: &Prefix) -> Config {
    // iceoryx2 would warn on stderr that no iceoryx2 config file exists (this
    // crate sets what it needs); IOX2_LOG_LEVEL still selects more output.
    set_log_level_from_env_or(LogLevel::Error);
    let mut cfg = Config::global_config().clone();
    // A Prefix only holds [A-Za-z0-9_-] and is short: always a valid file name.
    if let Ok(name) = FileName::new(prefix.iceoryx_file_prefix().as_bytes()) {
        cfg.global.prefix = name;
    }
    cfg
}

/// The event id of "sent": a sample is waiting (what `Notifier::notify` emits).
pub const EVENT_SENT: usize = 0;
/// The event id a notifier emits when it is created: a new publisher is up.
pub const EVENT_NOTIFIER_CREATED: usize = 1;
/// The event id a notifier emits when it is dropped: its publisher is leaving.
pub const EVENT_NOTIFIER_DROPPED: usize = 2;

/// One process's access to the services of its process set.
pub struct Bus {
    node: Node<Ipc>,
    names: ServiceNames,
    limits: ServiceLimits,
    prefix: Prefix,
}

impl Bus {
    /// Creates this process's iceoryx2 node `node_name` in the set `prefix`.
    ///
    /// The node registers iceoryx2's SIGINT/SIGTERM handling: `WaitSet` runs and
    /// `Node::wait` then report the termination request instead of the process dying
    /// mid-send, so the process drops its ports and its shared memory is released.
    pub fn new(prefix: &Prefix, limits: &ServiceLimits, node_name: &str) -> Result<Self, BusError> {
        let name = NodeName::new(node_name).map_err(ctx(format!("node name `{node_name}`")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&iceoryx_config(prefix))
            .create::<Ipc>()
            .map_err(ctx(format!("creating iceoryx2 node `{node_name}`")))?;
        Ok(Self {
            node,
            names: ServiceNames::new(prefix),
            limits: limits.clone(),
            prefix: prefix.clone(),
        })
    }

    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }
    pub fn limits(&self) -> &ServiceLimits {
        &self.limits
    }
    pub fn prefix(&self) -> &Prefix {
        &self.prefix
    }

    fn service_name(name: &str) -> Result<ServiceName, BusError> {
        ServiceName::new(name).map_err(ctx(format!("service name `{name}`")))
    }

    /// The frame service: `[u8]` image payload behind a [`FrameHeader`].
    pub fn frames(&self) -> Result<FrameService, BusError> {
        let l = &self.limits;
        self.node
            .service_builder(&Self::service_name(&self.names.frames)?)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .enable_safe_overflow(true)
            .history_size(l.frame_history)
            .subscriber_max_buffer_size(l.frame_subscriber_buffer)
            .subscriber_max_borrowed_samples(2)
            .max_subscribers(l.max_subscribers)
            .max_publishers(l.max_publishers)
            .open_or_create()
            .map_err(ctx(format!("opening service `{}`", self.names.frames)))
    }

    /// A frame publisher able to loan `max_frame_bytes` slices (allocated once, here).
    pub fn frame_publisher(&self, service: &FrameService) -> Result<FramePublisher, BusError> {
        service
            .publisher_builder()
            .initial_max_slice_len(self.limits.max_frame_bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .create()
            .map_err(ctx("creating the frame publisher"))
    }

    pub fn frame_subscriber(&self, service: &FrameService) -> Result<FrameSubscriber, BusError> {
        service
            .subscriber_builder()
            .create()
            .map_err(ctx("creating a frame subscriber"))
    }

    fn messages<T: std::fmt::Debug + ZeroCopySend>(
        &self,
        name: &str,
        history: usize,
    ) -> Result<MessageService<T>, BusError> {
        let l = &self.limits;
        self.node
            .service_builder(&Self::service_name(name)?)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .history_size(history)
            .subscriber_max_buffer_size(l.message_subscriber_buffer)
            .subscriber_max_borrowed_samples(4)
            .max_subscribers(l.max_subscribers)
            .max_publishers(l.max_publishers)
            .open_or_create()
            .map_err(ctx(format!("opening service `{name}`")))
    }

    /// Poses, one per processed frame.
    pub fn poses(&self) -> Result<MessageService<PoseMsg>, BusError> {
        self.messages(&self.names.poses, 0)
    }

    /// Reference poses; a late subscriber gets the latest one.
    pub fn references(&self) -> Result<MessageService<ReferencePose>, BusError> {
        self.messages(&self.names.reference, 1)
    }

    /// Poses of a simulated vehicle (where the synthetic camera is); a late
    /// subscriber gets the latest one.
    pub fn vehicle(&self) -> Result<MessageService<ReferencePose>, BusError> {
        self.messages(&self.names.vehicle, 1)
    }

    /// The carrier (the target in the mocap world, with its velocity); a late
    /// subscriber gets the latest one.
    pub fn carrier(&self) -> Result<MessageService<ReferencePose>, BusError> {
        self.messages(&self.names.carrier, 1)
    }

    /// Commands of the landing controller; a late subscriber gets the latest one.
    pub fn controls(&self) -> Result<MessageService<ControlCommand>, BusError> {
        self.messages(&self.names.control, 1)
    }

    /// The Event service called `name` (one of the `*_event` names).
    ///
    /// A new notifier announces itself ([`EVENT_NOTIFIER_CREATED`]): every source
    /// creates its publisher before its notifier, so a listener that wakes on the
    /// announcement and calls `receive` (or `update_connections`) maps the new
    /// publisher's data segment then, not when the first frame is already waiting
    /// (mapping and locking megabytes of frames costs milliseconds).
    pub fn event(&self, name: &str) -> Result<EventService, BusError> {
        let l = &self.limits;
        self.node
            .service_builder(&Self::service_name(name)?)
            .event()
            .max_listeners(l.max_subscribers)
            .max_notifiers(l.max_publishers)
            .notifier_created_event(EventId::new(EVENT_NOTIFIER_CREATED))
            .notifier_dropped_event(EventId::new(EVENT_NOTIFIER_DROPPED))
            .open_or_create()
            .map_err(ctx(format!("opening event service `{name}`")))
    }

    pub fn notifier(&self, service: &EventService) -> Result<EventNotifier, BusError> {
        service
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SENT))
            .create()
            .map_err(ctx("creating a notifier"))
    }

    pub fn listener(&self, service: &EventService) -> Result<EventListener, BusError> {
        service
            .listener_builder()
            .create()
            .map_err(ctx("creating a listener"))
    }
}

/// What [`cleanup_dead_nodes`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cleanup {
    pub alive: usize,
    pub dead_removed: usize,
    pub dead_failed: usize,
}

/// Removes the stale resources of every dead node of the set `prefix` (a process
/// that was SIGKILLed or crashed leaves its ports and node files behind; a restarted
/// process could otherwise not reconnect to a full service).
pub fn cleanup_dead_nodes(prefix: &Prefix) -> Result<Cleanup, BusError> {
    let cfg = iceoryx_config(prefix);
    let mut out = Cleanup::default();
    Node::<Ipc>::list(&cfg, |state| {
        match state {
            NodeState::Alive(_) => out.alive += 1,
            NodeState::Dead(dead) => match dead.try_remove_stale_resources() {
                Ok(()) => out.dead_removed += 1,
                Err(_) => out.dead_failed += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(ctx("listing iceoryx2 nodes"))?;
    Ok(out)
}

/// Names and process ids of the live nodes of the set `prefix`.
pub fn alive_nodes(prefix: &Prefix) -> Result<Vec<(String, u32)>, BusError> {
    use iceoryx2::node::NodeView;
    let cfg = iceoryx_config(prefix);
    let mut out = Vec::new();
    Node::<Ipc>::list(&cfg, |state| {
        if let NodeState::Alive(view) = &state {
            if let Some(d) = view.details() {
                out.push((d.name().as_str().to_string(), d.process_id().value() as u32));
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ctx("listing iceoryx2 nodes"))?;
    Ok(out)
}

/// Files of the set `prefix` still present in /dev/shm and under iceoryx2's root
/// directory (empty after a clean shutdown).
pub fn leftover_files(prefix: &Prefix) -> Vec<PathBuf> {
    let cfg = iceoryx_config(prefix);
    let file_prefix = prefix.iceoryx_file_prefix();
    let root = PathBuf::from(cfg.global.root_path().to_string());
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), root];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) && !dir.starts_with("/dev/shm") {
                stack.push(path);
            } else if e.file_name().to_string_lossy().starts_with(&file_prefix) {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// Removes the leftover files of the set `prefix` (after every process of the set
/// has exited and dead nodes were cleaned up); returns the ones removed.
pub fn remove_leftover_files(prefix: &Prefix) -> Vec<PathBuf> {
    leftover_files(prefix)
        .into_iter()
        .filter(|p| std::fs::remove_file(p).is_ok())
        .collect()
}

/// Removes the leftover files of a set when dropped, so tests and benchmarks leave
/// nothing in /dev/shm. It must drop after every node of the set: make it the first
/// local of a test (locals drop in reverse) or the last field of a struct.
#[derive(Debug)]
pub struct LeftoverGuard(pub Prefix);

impl Drop for LeftoverGuard {
    fn drop(&mut self) {
        remove_leftover_files(&self.0);
    }
}
