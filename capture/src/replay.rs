//! Recorded frames replayed onto the frame service, as a camera would deliver them.
//!
//! Paced mode hands frames out at the recorded rate (truth.csv `t_ns`) or a fixed
//! `fps`, on absolute monotonic deadlines (no drift). Each frame is decoded straight
//! into a loaned shared-memory slice ahead of its deadline; at the deadline it is
//! stamped (capture time = hand-out time), its truth pose goes out on the reference
//! service, and the frame is sent and the frame event notified.
//!
//! As-fast-as-possible mode decodes every frame first and then publishes them
//! back to back with ONE frame in flight: the next frame goes out when the pose of
//! the previous one arrives. That measures the estimator's throughput without the
//! transport ever overwriting an unread frame (the frame queue drops its oldest
//! sample when full, by design, so that a slow subscriber never blocks the source).
//!
//! A frame that does not decode is logged and published flagged corrupt with an
//! empty payload, so that every frame of the recording is accounted for downstream.

mod decode;
mod outlet;
mod recording;

pub use decode::{DecodeError, PendingPng};
pub use outlet::{FrameMeta, FrameOutlet, Sent};
pub use recording::{RecordedFrame, Recording, DEFAULT_PERIOD_NS};

use std::path::PathBuf;
use std::time::Duration;

use iceoryx2::prelude::PortFactory;
use shm_config::bus::{Bus, EventListener, MessageSubscriber};
use shm_config::{clock, PoseMsg};

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub dir: PathBuf,
    /// Fixed rate; `None`: the recorded rate.
    pub fps: Option<f64>,
    pub looping: bool,
    pub as_fast_as_possible: bool,
    pub publish_truth: bool,
    /// Stop after this many frames (all passes of a loop together).
    pub max_frames: Option<u64>,
    /// Wait (up to `wait_timeout`) for an estimator (a pose publisher, which has
    /// subscribed to frames before it publishes) before the first frame.
    pub wait_for_estimator: bool,
    pub wait_timeout: Duration,
    /// As fast as possible: give up waiting for a frame's pose after this long.
    pub pose_timeout: Duration,
}

impl ReplayOptions {
    pub fn new(dir: PathBuf) -> Self {
        Self {
            dir,
            fps: None,
            looping: false,
            as_fast_as_possible: false,
            publish_truth: true,
            max_frames: None,
            wait_for_estimator: false,
            wait_timeout: Duration::from_secs(10),
            pose_timeout: Duration::from_secs(2),
        }
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayStats {
    pub published: u64,
    pub corrupt: u64,
    /// Frames handed out after their deadline (decoding was too slow).
    pub late: u64,
    /// As fast as possible: frames whose pose never came back in time.
    pub pose_timeouts: u64,
    /// The run ended on SIGINT/SIGTERM.
    pub interrupted: bool,
    /// Monotonic time of the first and last hand-out.
    pub first_ns: u64,
    pub last_ns: u64,
}

/// A replay ready to run: recording loaded, services open.
pub struct Replay<'a> {
    opts: ReplayOptions,
    bus: &'a Bus,
    recording: Recording,
    outlet: FrameOutlet,
}

impl<'a> Replay<'a> {
    /// Loads the recording and opens the services (every error a setup error).
    pub fn open(opts: &ReplayOptions, bus: &'a Bus) -> anyhow::Result<Self> {
        Ok(Self {
            recording: Recording::load(&opts.dir)?,
            outlet: FrameOutlet::open(bus)?,
            opts: opts.clone(),
            bus,
        })
    }

    /// Replays until the recording (or `max_frames`) ends or a termination signal.
    pub fn run(mut self) -> anyhow::Result<ReplayStats> {
        let mut stats = ReplayStats::default();
        let (opts, bus) = (&self.opts, self.bus);
        wait_for_estimator(opts, bus, &self.outlet)?;
        if opts.as_fast_as_possible {
            fast(opts, bus, &self.recording, &mut self.outlet, &mut stats)?;
        } else {
            paced(opts, bus, &self.recording, &mut self.outlet, &mut stats)?;
        }
        Ok(stats)
    }
}

fn terminated(bus: &Bus) -> bool {
    bus.node().wait(Duration::ZERO).is_err()
}

fn wait_for_estimator(opts: &ReplayOptions, bus: &Bus, outlet: &FrameOutlet) -> anyhow::Result<()> {
    if !opts.wait_for_estimator {
        return Ok(());
    }
    let poses = bus.poses()?;
    let until = clock::monotonic_ns() + opts.wait_timeout.as_nanos() as u64;
    while poses.dynamic_config().number_of_publishers() == 0 || outlet.subscribers() == 0 {
        if clock::monotonic_ns() > until {
            eprintln!(
                "replay: no estimator after {:?}; starting anyway",
                opts.wait_timeout
            );
            return Ok(());
        }
        // Start-up only: a short sleep, not part of the frame path.
        if bus.node().wait(Duration::from_millis(5)).is_err() {
            return Ok(());
        }
    }
    Ok(())
}

/// The frames of every pass, in order, until `max_frames`.
fn schedule(opts: &ReplayOptions, n: usize) -> impl Iterator<Item = (u64, usize, bool)> + '_ {
    let passes = if opts.looping { u64::MAX } else { 1 };
    (0..passes)
        .flat_map(move |pass| (0..n).map(move |i| (pass, i, pass > 0 && i == 0)))
        .take(opts.max_frames.map_or(usize::MAX, |m| m as usize))
}

fn paced(
    opts: &ReplayOptions,
    bus: &Bus,
    rec: &Recording,
    outlet: &mut FrameOutlet,
    stats: &mut ReplayStats,
) -> anyhow::Result<()> {
    let t0_rec = rec.frames[0].t_ns;
    let pass_ns = match opts.fps {
        Some(f) => (rec.frames.len() as f64 * 1e9 / f) as u64,
        None => rec.duration_ns(),
    };
    // The first frame goes out after one decode's worth of lead time.
    let start = clock::monotonic_ns() + 20_000_000;
    for (k, (pass, i, looped)) in schedule(opts, rec.frames.len()).enumerate() {
        if terminated(bus) {
            stats.interrupted = true;
            break;
        }
        let f = &rec.frames[i];
        let offset = match opts.fps {
            Some(fps) => ((k as u64 % rec.frames.len() as u64) as f64 * 1e9 / fps) as u64,
            None => f.t_ns - t0_rec,
        };
        let deadline = start + pass * pass_ns + offset;
        let what = f.path.display().to_string();
        let truth = opts.publish_truth.then_some(f.truth.map(|t| t.1)).flatten();
        let meta = FrameMeta {
            source_index: f.index,
            source_t_ns: f.t_ns,
            looped,
        };
        let sent = match PendingPng::open(&f.png, &what) {
            Ok(png) => outlet.send(
                (png.width(), png.height()),
                meta,
                Some(deadline),
                truth.as_ref(),
                |buf| png.decode_into(buf),
            )?,
            Err(e) => outlet.send((0, 0), meta, Some(deadline), truth.as_ref(), |_| Err(e))?,
        };
        account(stats, sent);
        if stats.last_ns > deadline + 1_000_000 {
            stats.late += 1;
        }
    }
    Ok(())
}

fn account(stats: &mut ReplayStats, sent: Sent) {
    let now = clock::monotonic_ns();
    if stats.published == 0 {
        stats.first_ns = now;
    }
    stats.last_ns = now;
    stats.published += 1;
    if matches!(sent, Sent::Corrupt(_)) {
        stats.corrupt += 1;
    }
}

/// A frame decoded ahead: width, height, packed RGB8.
type Decoded = (u32, u32, Vec<u8>);

fn fast(
    opts: &ReplayOptions,
    bus: &Bus,
    rec: &Recording,
    outlet: &mut FrameOutlet,
    stats: &mut ReplayStats,
) -> anyhow::Result<()> {
    // Decode everything first: the loop below only copies.
    let decoded: Vec<Result<Decoded, DecodeError>> = rec
        .frames
        .iter()
        .map(|f| {
            let png = PendingPng::open(&f.png, &f.path.display().to_string())?;
            let (w, h) = (png.width(), png.height());
            let mut buf = vec![0u8; png.len()];
            png.decode_into(&mut buf)?;
            Ok((w, h, buf))
        })
        .collect();
    let poses = bus.poses()?;
    let pose_sub: MessageSubscriber<PoseMsg> = poses
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("creating the pose subscriber: {e:?}"))?;
    let pose_listener = bus.listener(&bus.event(&bus.names().poses_event)?)?;
    for (_, i, looped) in schedule(opts, rec.frames.len()) {
        if terminated(bus) {
            stats.interrupted = true;
            break;
        }
        let f = &rec.frames[i];
        let truth = opts.publish_truth.then_some(f.truth.map(|t| t.1)).flatten();
        let meta = FrameMeta {
            source_index: f.index,
            source_t_ns: f.t_ns,
            looped,
        };
        let sent = match &decoded[i] {
            Ok((w, h, data)) => outlet.send((*w, *h), meta, None, truth.as_ref(), |buf| {
                buf.copy_from_slice(data);
                Ok::<(), DecodeError>(())
            })?,
            Err(e) => {
                let e = e.to_string();
                outlet.send((0, 0), meta, None, truth.as_ref(), |_| Err(e))?
            }
        };
        account(stats, sent);
        let seq = match sent {
            Sent::Frame(s) | Sent::Corrupt(s) => s,
        };
        if !await_pose(&pose_sub, &pose_listener, seq, opts.pose_timeout) {
            stats.pose_timeouts += 1;
        }
    }
    Ok(())
}

/// Sleeps on the pose event until the pose of frame `seq` (or a later one) arrives.
fn await_pose(
    sub: &MessageSubscriber<PoseMsg>,
    listener: &EventListener,
    seq: u64,
    timeout: Duration,
) -> bool {
    let until = clock::monotonic_ns() + timeout.as_nanos() as u64;
    loop {
        while let Ok(Some(p)) = sub.receive() {
            if p.frame_sequence >= seq {
                return true;
            }
        }
        let now = clock::monotonic_ns();
        if now >= until {
            return false;
        }
        if listener
            .timed_wait(|_| {}, Duration::from_nanos(until - now))
            .is_err()
        {
            return false;
        }
    }
}
