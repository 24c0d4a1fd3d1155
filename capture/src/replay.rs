//! Recorded frames replayed onto the frame service, as a camera would deliver them.
//!
//! Two inputs ([`ReplayInput`]): a directory of PNG frames with its truth.csv (the
//! layout of `shared/samples`), or an MCAP file with `foxglove.RawImage` (or
//! `foxglove.CompressedImage`, JPEG or PNG) frames and `/reference` truth (what `record` and `synth record --mcap` write; see [`mcap`]).
//!
//! Paced mode hands frames out at the recorded rate (truth.csv `t_ns`, the MCAP
//! images' capture stamps) or a fixed `fps`, on absolute monotonic deadlines (no
//! drift). Each frame is decoded straight into a loaned shared-memory slice ahead of
//! its deadline; at the deadline it is stamped (capture time = hand-out time), its
//! truth pose goes out on the reference service, and the frame is sent and the frame
//! event notified.
//!
//! As-fast-as-possible mode decodes every frame first and then publishes them
//! back to back with ONE frame in flight: the next frame goes out when the pose of
//! the previous one arrives. That measures the estimator's throughput without the
//! transport ever overwriting an unread frame (the frame queue drops its oldest
//! sample when full, by design, so that a slow subscriber never blocks the source).
//!
//! A PNG that does not decode is logged and published flagged corrupt with an
//! empty payload, so that every frame of the recording is accounted for downstream;
//! a malformed MCAP message or damaged chunk is named, counted and skipped at load.
//! A frame larger than the frame service takes is published flagged corrupt too:
//! a bad frame, not the end of the source.

mod decode;
mod input;
pub mod mcap;
mod outlet;
mod recording;

pub use decode::{DecodeError, PendingPng};
pub use input::{Opened, PassFrame, Recorded, ReplayInput};
pub use outlet::{FrameMeta, FrameOutlet, Sent, END_LINGER};
pub use recording::{RecordedFrame, Recording, DEFAULT_PERIOD_NS};

use std::path::PathBuf;
use std::time::Duration;

use shm_config::bus::{Bus, EventListener, MessageSubscriber};
use shm_config::{clock, PoseMsg};

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub input: ReplayInput,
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
    /// Replays the PNG recording `dir`.
    pub fn new(dir: PathBuf) -> Self {
        Self::of(ReplayInput::Dir(dir))
    }

    /// Replays `input`, with the defaults: recorded rate, once, truth published.
    pub fn of(input: ReplayInput) -> Self {
        Self {
            input,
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
    /// Malformed messages of an MCAP file, skipped.
    pub skipped: u64,
    /// Damaged chunks of an MCAP file (bad CRC), skipped whole with their frames.
    pub damaged_chunks: u64,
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
    recording: Recorded,
    outlet: FrameOutlet,
}

impl<'a> Replay<'a> {
    /// Loads the recording and opens the services (every error a setup error).
    pub fn open(opts: &ReplayOptions, bus: &'a Bus) -> anyhow::Result<Self> {
        Self::with_recording(opts, bus, Recorded::load(&opts.input)?)
    }

    /// Opens the services for a recording already loaded from `opts.input`.
    pub fn with_recording(
        opts: &ReplayOptions,
        bus: &'a Bus,
        recording: Recorded,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            recording,
            outlet: FrameOutlet::open(bus, "replay")?,
            opts: opts.clone(),
            bus,
        })
    }

    /// The loaded recording.
    pub fn recording(&self) -> &Recorded {
        &self.recording
    }

    /// Replays until the recording (or `max_frames`) ends or a termination signal.
    pub fn run(mut self) -> anyhow::Result<ReplayStats> {
        let mut stats = ReplayStats {
            skipped: self.recording.skipped(),
            damaged_chunks: self.recording.damaged_chunks(),
            ..ReplayStats::default()
        };
        let (opts, bus) = (&self.opts, self.bus);
        if opts.wait_for_estimator {
            self.outlet.wait_for_estimator(bus, opts.wait_timeout)?;
        }
        self.outlet.connect();
        if opts.as_fast_as_possible {
            fast(opts, bus, &self.recording, &mut self.outlet, &mut stats)?;
        } else {
            paced(opts, bus, &self.recording, &mut self.outlet, &mut stats)?;
        }
        if !stats.interrupted {
            self.outlet.linger(bus);
        }
        Ok(stats)
    }
}

fn terminated(bus: &Bus) -> bool {
    bus.node().wait(Duration::ZERO).is_err()
}

/// Passes over the recording: one, or endless with `--loop`.
fn passes(opts: &ReplayOptions) -> u64 {
    if opts.looping {
        u64::MAX
    } else {
        1
    }
}

fn paced(
    opts: &ReplayOptions,
    bus: &Bus,
    rec: &Recorded,
    outlet: &mut FrameOutlet,
    stats: &mut ReplayStats,
) -> anyhow::Result<()> {
    let t0_rec = rec.first_t_ns();
    let pass_ns = match opts.fps {
        Some(f) => (rec.len() as f64 * 1e9 / f) as u64,
        None => rec.duration_ns(),
    };
    let limit = opts.max_frames.unwrap_or(u64::MAX);
    // The first frame goes out after one decode's worth of lead time.
    let start = clock::monotonic_ns() + 20_000_000;
    for pass in 0..passes(opts) {
        for (i, f) in rec.pass()?.enumerate() {
            if stats.published >= limit {
                return Ok(());
            }
            if terminated(bus) {
                stats.interrupted = true;
                return Ok(());
            }
            let offset = match opts.fps {
                Some(fps) => (i as f64 * 1e9 / fps) as u64,
                None => f.t_ns.saturating_sub(t0_rec),
            };
            let deadline = start + pass * pass_ns + offset;
            let truth = f.truth.filter(|_| opts.publish_truth);
            let meta = FrameMeta {
                source_index: f.index,
                source_t_ns: f.t_ns,
                looped: pass > 0 && i == 0,
                exposure_ns: None,
            };
            let sent = match f.open() {
                Ok(o) => outlet.send(o.size(), meta, Some(deadline), truth.as_ref(), |buf| {
                    o.fill(buf)
                })?,
                Err(e) => outlet.send((0, 0), meta, Some(deadline), truth.as_ref(), |_| Err(e))?,
            };
            account(stats, sent);
            if stats.last_ns > deadline + 1_000_000 {
                stats.late += 1;
            }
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

/// A frame decoded ahead: what it is, and its size and packed RGB8 (or why not).
struct Decoded {
    meta: FrameMeta,
    truth: Option<estimator::Pose>,
    pixels: Result<(u32, u32, Vec<u8>), String>,
}

fn decode_all(rec: &Recorded, opts: &ReplayOptions) -> anyhow::Result<Vec<Decoded>> {
    let decoded = rec
        .pass()?
        .map(|f| Decoded {
            meta: FrameMeta {
                source_index: f.index,
                source_t_ns: f.t_ns,
                looped: false,
                exposure_ns: None,
            },
            truth: f.truth.filter(|_| opts.publish_truth),
            pixels: f.open().and_then(|o| {
                let (w, h) = o.size();
                let mut buf = vec![0u8; w as usize * h as usize * 3];
                o.fill(&mut buf)?;
                Ok((w, h, buf))
            }),
        })
        .collect();
    Ok(decoded)
}

fn fast(
    opts: &ReplayOptions,
    bus: &Bus,
    rec: &Recorded,
    outlet: &mut FrameOutlet,
    stats: &mut ReplayStats,
) -> anyhow::Result<()> {
    // Decode everything first: the loop below only copies.
    let decoded = decode_all(rec, opts)?;
    let poses = bus.poses()?;
    let pose_sub: MessageSubscriber<PoseMsg> = poses
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("creating the pose subscriber: {e:?}"))?;
    let pose_listener = bus.listener(&bus.event(&bus.names().poses_event)?)?;
    let limit = opts.max_frames.unwrap_or(u64::MAX);
    for pass in 0..passes(opts) {
        for (i, d) in decoded.iter().enumerate() {
            if stats.published >= limit {
                return Ok(());
            }
            if terminated(bus) {
                stats.interrupted = true;
                return Ok(());
            }
            let meta = FrameMeta {
                looped: pass > 0 && i == 0,
                exposure_ns: None,
                ..d.meta
            };
            let sent = match &d.pixels {
                Ok((w, h, data)) => outlet.send((*w, *h), meta, None, d.truth.as_ref(), |buf| {
                    buf.copy_from_slice(data);
                    Ok::<(), String>(())
                })?,
                Err(e) => outlet.send((0, 0), meta, None, d.truth.as_ref(), |_| Err(e))?,
            };
            account(stats, sent);
            let seq = match sent {
                Sent::Frame(s) | Sent::Corrupt(s) => s,
            };
            if !await_pose(&pose_sub, &pose_listener, seq, opts.pose_timeout) {
                stats.pose_timeouts += 1;
            }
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
