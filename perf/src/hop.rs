//! One frame hop, publisher -> woken subscriber, over iceoryx2 or over a unix socket.
//!
//! The benchmark's question: how long from "the frame is ready, send it" to "the
//! consumer, woken from its sleep, holds the whole frame"? Both transports answer the
//! same way: the sender stamps CLOCK_MONOTONIC just before sending, the receiver in
//! another thread stamps when it holds the complete frame, and reports the difference
//! back on a side channel (not timed). One frame is in flight at a time, so no queueing
//! is measured.
//! - iceoryx2: the frame is written into a loaned shared-memory sample, sent (a pointer
//!   handed over), then the Event is notified; the subscriber sleeps in a WaitSet on
//!   the listener. Cost independent of the frame size: zero copy.
//! - unix socket: the same bytes written into a `UnixStream` and read into the
//!   receiver's buffer: two copies through the kernel, proportional to the size.
//!
//! What is and is not in the hop:
//! - Writing the pixels is the producer's work (a decoder or the renderer writes
//!   straight into the loan) and is measured by the process set as "capture ->
//!   frame sent"; the hop starts when the frame is ready. So the iceoryx2 sender
//!   loans uninitialised memory and writes only the markers the receiver checks, as
//!   iceoryx2's own benchmarks do. Filling 25 MB before each send would also leave
//!   the receiver idle for milliseconds, and what would then be timed is how fast
//!   an idle CPU wakes, not the transport (measure that with a `gap`).
//! - Both receivers run under SCHED_FIFO when the system allows it, as the
//!   estimator does in the process set ([`shm_config::sched`]); otherwise a busy
//!   machine's time slices, not the transport, make the tail.

use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use shm_config::bus::{iceoryx_config, Ipc};
use shm_config::monotonic_ns;
use shm_config::names::Prefix;
use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;
use std::time::Duration;

/// The stamp travelling with each iceoryx2 frame.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("perf::HopHeader.v1")]
#[repr(C)]
pub struct HopHeader {
    pub sequence: u64,
    pub sent_ns: u64,
}

/// `sequence` of the message that stops the receiving thread.
const STOP: u64 = u64::MAX;

/// How long a hop may take before the receiver is declared gone.
const ACK_TIMEOUT: Duration = Duration::from_secs(10);

/// A frame transport under test.
pub trait Hop {
    /// Sends one frame and returns its one-way latency, ns.
    fn hop(&mut self) -> Result<u64>;
}

/// Runs `warmup` untimed hops, then `count` timed ones, into a latency histogram;
/// `gap` is slept before each hop (not timed).
pub fn measure(
    hop: &mut dyn Hop,
    warmup: usize,
    count: usize,
    gap: Duration,
) -> Result<hdrhistogram::Histogram<u64>> {
    for _ in 0..warmup {
        hop.hop()?;
    }
    let mut h = crate::latency::new_histogram();
    for _ in 0..count {
        if !gap.is_zero() {
            std::thread::sleep(gap);
        }
        crate::latency::record(&mut h, hop.hop()?);
    }
    Ok(h)
}

/// Frame sizes of the benchmark: (label, bytes) of 640x480, 1920x1080, 3840x2160 RGB8.
pub const FRAME_SIZES: [(&str, usize); 3] = [
    ("640x480x3", 640 * 480 * 3),
    ("1920x1080x3", 1920 * 1080 * 3),
    ("3840x2160x3", 3840 * 2160 * 3),
];

/// The byte the receiver checks at both ends of frame `seq` (detects a torn or stale frame).
fn marker(seq: u64) -> u8 {
    (seq % 251) as u8
}

fn wait_ack(rx: &Receiver<Result<u64, String>>) -> Result<u64> {
    match rx.recv_timeout(ACK_TIMEOUT) {
        Ok(Ok(ns)) => Ok(ns),
        Ok(Err(why)) => Err(anyhow!("receiver: {why}")),
        Err(_) => Err(anyhow!("receiver did not answer within {ACK_TIMEOUT:?}")),
    }
}

/// iceoryx2 publish-subscribe of `[u8]` frames, subscriber woken by an Event.
pub struct IceoryxHop {
    publisher: iceoryx2::port::publisher::Publisher<Ipc, [u8], HopHeader>,
    notifier: iceoryx2::port::notifier::Notifier<Ipc>,
    acks: Receiver<Result<u64, String>>,
    thread: Option<JoinHandle<()>>,
    size: usize,
    sequence: u64,
    _node: Node<Ipc>,
    /// Last field, so it drops after the node: removes the hop's files from /dev/shm.
    _cleanup: shm_config::LeftoverGuard,
}

impl IceoryxHop {
    /// Sets up the services (named after `tag`, under a prefix private to this process)
    /// and the subscriber thread, for frames of `size` bytes.
    pub fn new(tag: &str, size: usize) -> Result<Self> {
        let prefix = Prefix::new(&format!("perfhop{}{tag}", std::process::id()))?;
        let config = iceoryx_config(&prefix);
        let node = NodeBuilder::new()
            .config(&config)
            .create::<Ipc>()
            .map_err(|e| anyhow!("creating the node: {e:?}"))?;
        let data_name = format!("perf/hop/{tag}");
        let event_name = format!("perf/hop/{tag}/event");
        let service = open_data(&node, &data_name)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(size)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| anyhow!("creating the publisher: {e:?}"))?;
        let event = open_event(&node, &event_name)?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| anyhow!("creating the notifier: {e:?}"))?;
        let (ack_tx, acks) = mpsc::channel();
        let (ready_tx, ready) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name(format!("hop-sub-{tag}"))
            .spawn(move || iceoryx_receiver(config, data_name, event_name, ready_tx, ack_tx))
            .context("spawning the subscriber thread")?;
        match ready.recv_timeout(ACK_TIMEOUT) {
            Ok(Ok(())) => {}
            Ok(Err(why)) => return Err(anyhow!("subscriber thread: {why}")),
            Err(_) => return Err(anyhow!("subscriber thread did not start")),
        }
        Ok(Self {
            publisher,
            notifier,
            acks,
            thread: Some(thread),
            size,
            sequence: 0,
            _node: node,
            _cleanup: shm_config::LeftoverGuard(prefix),
        })
    }

    fn send(&mut self, sequence: u64) -> Result<()> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(self.size)
            .map_err(|e| anyhow!("loaning a sample: {e:?}"))?;
        let payload = sample.payload_mut();
        let m = marker(sequence);
        if let Some(first) = payload.first_mut() {
            first.write(m);
        }
        if let Some(last) = payload.last_mut() {
            last.write(m);
        }
        // SAFETY: the payload is bytes of a shared-memory segment the OS handed out
        // zero-filled (every bit pattern is a valid u8); only the two marker bytes
        // carry meaning and both were written above. The pixels in between are the
        // producer's work, outside the hop (module doc).
        let mut sample = unsafe { sample.assume_init() };
        *sample.user_header_mut() = HopHeader {
            sequence,
            sent_ns: monotonic_ns(),
        };
        sample.send().map_err(|e| anyhow!("sending: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| anyhow!("notifying: {e:?}"))?;
        Ok(())
    }
}

fn open_data(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], HopHeader>> {
    node.service_builder(&ServiceName::new(name).map_err(|e| anyhow!("{name}: {e:?}"))?)
        .publish_subscribe::<[u8]>()
        .user_header::<HopHeader>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(1)
        .open_or_create()
        .map_err(|e| anyhow!("opening {name}: {e:?}"))
}

fn open_event(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>> {
    node.service_builder(&ServiceName::new(name).map_err(|e| anyhow!("{name}: {e:?}"))?)
        .event()
        .open_or_create()
        .map_err(|e| anyhow!("opening {name}: {e:?}"))
}

/// SCHED_FIFO priority of the receiving threads (the process set's default).
const RECEIVER_PRIORITY: u8 = 10;

/// Puts the calling receiver thread under SCHED_FIFO, as the estimator runs in the
/// process set (see the module doc); refused without privileges, then it stays normal.
fn realtime_receiver() {
    let _ = shm_config::sched::make_realtime(RECEIVER_PRIORITY, false);
}

/// Whether the receiver threads get SCHED_FIFO here (probed on a thread of its own:
/// `sched_setscheduler(0, ..)` changes only the calling thread).
pub fn receivers_realtime() -> bool {
    std::thread::spawn(|| shm_config::sched::make_realtime(RECEIVER_PRIORITY, false).is_ok())
        .join()
        .unwrap_or(false)
}

/// The subscriber thread: its own node and ports (iceoryx2 ports stay in their thread).
fn iceoryx_receiver(
    config: iceoryx2::config::Config,
    data_name: String,
    event_name: String,
    ready: Sender<Result<(), String>>,
    acks: Sender<Result<u64, String>>,
) {
    let setup = || -> Result<_> {
        let node = NodeBuilder::new()
            .config(&config)
            .create::<Ipc>()
            .map_err(|e| anyhow!("node: {e:?}"))?;
        let sub = open_data(&node, &data_name)?
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow!("subscriber: {e:?}"))?;
        let listener = open_event(&node, &event_name)?
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("listener: {e:?}"))?;
        let waitset = WaitSetBuilder::new()
            .create::<Ipc>()
            .map_err(|e| anyhow!("waitset: {e:?}"))?;
        Ok((node, sub, listener, waitset))
    };
    let (_node, sub, listener, waitset) = match setup() {
        Ok(v) => v,
        Err(e) => {
            let _ = ready.send(Err(format!("{e:#}")));
            return;
        }
    };
    let guard = match waitset.attach_notification(&listener) {
        Ok(g) => g,
        Err(e) => {
            let _ = ready.send(Err(format!("attach: {e:?}")));
            return;
        }
    };
    realtime_receiver();
    let _ = ready.send(Ok(()));
    let mut stop = false;
    let _ = shm_config::wake::wait_and_process(&waitset, |id| {
        if id.has_event_from(&guard) {
            let _ = listener.try_wait(|_| {});
            while let Ok(Some(sample)) = sub.receive() {
                let now = monotonic_ns();
                let h = *sample.user_header();
                if h.sequence == STOP {
                    stop = true;
                    break;
                }
                let p = sample.payload();
                let m = marker(h.sequence);
                let intact = p.first() == Some(&m) && p.last() == Some(&m);
                let ack = if intact {
                    Ok(now.saturating_sub(h.sent_ns))
                } else {
                    Err(format!("frame {} arrived torn or stale", h.sequence))
                };
                if acks.send(ack).is_err() {
                    stop = true;
                }
            }
        }
        if stop {
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
}

impl Hop for IceoryxHop {
    fn hop(&mut self) -> Result<u64> {
        let seq = self.sequence;
        self.sequence += 1;
        self.send(seq)?;
        wait_ack(&self.acks)
    }
}

impl Drop for IceoryxHop {
    fn drop(&mut self) {
        if self.send(STOP).is_ok() {
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
        // If the stop could not be sent the thread is left to end with the process.
    }
}

/// The same frames through a unix-domain stream socket (the copying baseline).
pub struct SocketHop {
    tx: UnixStream,
    frame: Vec<u8>,
    acks: Receiver<Result<u64, String>>,
    thread: Option<JoinHandle<()>>,
    sequence: u64,
}

impl SocketHop {
    pub fn new(size: usize) -> Result<Self> {
        let (tx, mut rx) = UnixStream::pair().context("creating the socket pair")?;
        let (ack_tx, acks) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("hop-socket".into())
            .spawn(move || {
                realtime_receiver();
                let mut buf = vec![0u8; size];
                let mut head = [0u8; 16];
                // A failed read is the sender closing: the end of the benchmark.
                while rx.read_exact(&mut head).is_ok() && rx.read_exact(&mut buf).is_ok() {
                    let now = monotonic_ns();
                    let seq = u64::from_le_bytes(head[..8].try_into().unwrap_or_default());
                    let sent = u64::from_le_bytes(head[8..].try_into().unwrap_or_default());
                    let m = marker(seq);
                    let ack = if buf.first() == Some(&m) && buf.last() == Some(&m) {
                        Ok(now.saturating_sub(sent))
                    } else {
                        Err(format!("frame {seq} arrived torn"))
                    };
                    if ack_tx.send(ack).is_err() {
                        break;
                    }
                }
            })
            .context("spawning the socket reader")?;
        Ok(Self {
            tx,
            frame: vec![0u8; size],
            acks,
            thread: Some(thread),
            sequence: 0,
        })
    }
}

impl Hop for SocketHop {
    fn hop(&mut self) -> Result<u64> {
        let seq = self.sequence;
        self.sequence += 1;
        let m = marker(seq);
        if let Some(b) = self.frame.first_mut() {
            *b = m;
        }
        if let Some(b) = self.frame.last_mut() {
            *b = m;
        }
        let mut head = [0u8; 16];
        head[..8].copy_from_slice(&seq.to_le_bytes());
        head[8..].copy_from_slice(&monotonic_ns().to_le_bytes());
        self.tx
            .write_all(&head)
            .context("writing the frame header")?;
        self.tx
            .write_all(&self.frame)
            .context("writing the frame")?;
        wait_ack(&self.acks)
    }
}

impl Drop for SocketHop {
    fn drop(&mut self) {
        let _ = self.tx.shutdown(std::net::Shutdown::Both);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_transports_deliver_intact_frames_and_report_a_latency() {
        // Frame sizes with odd lengths and a single byte: markers at both ends.
        for size in [1usize, 4099] {
            let mut ice = IceoryxHop::new(&format!("test{size}"), size).unwrap();
            let mut sock = SocketHop::new(size).unwrap();
            for _ in 0..20 {
                // A latency is a positive duration well under the 10 s ack timeout.
                let a = ice.hop().unwrap();
                let b = sock.hop().unwrap();
                assert!(a > 0 && a < 10_000_000_000);
                assert!(b > 0 && b < 10_000_000_000);
            }
            assert_eq!(ice.sequence, 20);
        }
    }
}
