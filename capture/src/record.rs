//! `record`: frames, poses, references and the controller's commands off the services
//! into an MCAP file that Foxglove opens.
//!
//! Topics: `/camera/image` (foxglove.RawImage, protobuf), `/pose` (foxglove.PoseInFrame,
//! JSON, valid poses only: the camera in the target frame), `/reference` (same schema),
//! `/pose/stats` (every pose message's validity, reason and stage stamps, JSON, for
//! Foxglove's plot panel), `/command` (every `ControlCommand`: mode, attitude, thrust,
//! setpoints, valid flag, stamps, JSON; empty when no controller runs). Message
//! `log_time` is when the recorder took the sample, `publish_time` when it was sent,
//! and the message's own timestamp the frame's capture time (a command's: when it was
//! computed): all CLOCK_MONOTONIC ns (the file's metadata "clock" records the
//! offset to wall time). The recorder subscribes like any other subscriber: when it
//! falls behind (disk too slow) its queue overwrites the oldest frames and the gap is
//! counted, the pipeline never waits for it.
//!
//! A killed recorder (SIGKILL, a crash) cannot write the summary and footer, and
//! its open chunk still has the writer's placeholder length (u64::MAX): standard
//! readers reject such a file. So the recorder closes its chunks itself
//! ([`ChunkPolicy`]: at 1 MiB or 1 s of messages) and flushes the file after each,
//! so that every closed chunk is whole in the file; a kill loses the open chunk
//! only, and `record --recover IN OUT` ([`crate::record_recover`]) writes the
//! summary and footer a standard reader needs. (The flush hands the chunk to the
//! kernel, which a killed process cannot take back; it is not an fsync, so a power
//! cut can lose what the kernel had not written yet.)

use crate::foxglove::{
    encode_raw_image, raw_image_descriptor_set, timestamp, PoseInFrame, RawImage, POSE_IN_FRAME,
    POSE_IN_FRAME_SCHEMA, RAW_IMAGE,
};
use crate::record_command::{CommandJson, COMMAND_SCHEMA, COMMAND_SCHEMA_NAME};
use mcap::records::{MessageHeader, Metadata};
use shm_config::messages::{ControlCommand, FrameHeader, PixelFormat, PoseMsg, ReferencePose};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Chunk compression of the recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Compression {
    /// Fastest to write (the recorder shares the CPU with the estimator).
    None,
    /// Cheap compression (~2x on camera frames).
    #[default]
    Lz4,
    /// Smallest files, most CPU.
    Zstd,
}

/// A recording failure, with what was being written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("MCAP {what}: {source}")]
    Mcap {
        what: &'static str,
        source: mcap::McapError,
    },
    #[error("JSON of a {what}: {source}")]
    Json {
        what: &'static str,
        source: serde_json::Error,
    },
}

/// The error of an MCAP write, with what was being written (for `map_err`).
pub fn mcap_err(what: &'static str) -> impl FnOnce(mcap::McapError) -> RecordError {
    move |source| RecordError::Mcap { what, source }
}

/// When the recorder closes its open chunk. A closed chunk is whole in the file
/// (length, CRC, message index; the output flushed), so it survives a kill; the
/// open one is what a kill loses. Smaller chunks lose less, compress a little
/// worse and cost one write each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkPolicy {
    /// A chunk holds at most this many bytes of message records (uncompressed),
    /// or one message when that message alone is larger.
    pub max_bytes: u64,
    /// A chunk closes once its first message is this old (log times), ns; the
    /// live recorder also closes an idle chunk this old at its 200 ms tick.
    pub max_age_ns: u64,
}

impl Default for ChunkPolicy {
    /// 1 MiB (mcap's own default chunk size: one VGA RGB frame a chunk) or 1 s
    /// (the poses and commands of a run without frames).
    fn default() -> Self {
        ChunkPolicy {
            max_bytes: 1 << 20,
            max_age_ns: 1_000_000_000,
        }
    }
}

/// Bytes of a message record besides its data: opcode, length, channel,
/// sequence, log and publish times.
const MESSAGE_RECORD_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// What a recording holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordStats {
    pub frames: u64,
    /// Corrupt or malformed frames not written (counted, never fatal).
    pub frames_skipped: u64,
    pub poses: u64,
    pub valid_poses: u64,
    pub references: u64,
    pub commands: u64,
}

/// Writes the recording's channels into an MCAP file.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    image: u16,
    pose: u16,
    stats_channel: u16,
    reference: u16,
    command: u16,
    sequence: u32,
    buf: Vec<u8>,
    policy: ChunkPolicy,
    /// Message bytes in the open chunk, and its first message's log time (None:
    /// no chunk open).
    open_bytes: u64,
    open_since: Option<u64>,
    pub stats: RecordStats,
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording into `out`; `wall_minus_monotonic_ns` goes into the metadata so
    /// a reader can turn the monotonic stamps into wall time. Chunks as
    /// [`ChunkPolicy::default`].
    pub fn new(
        out: W,
        compression: Compression,
        wall_minus_monotonic_ns: i128,
    ) -> Result<Self, RecordError> {
        Self::with_chunks(
            out,
            compression,
            wall_minus_monotonic_ns,
            ChunkPolicy::default(),
        )
    }

    /// [`Self::new`] with chunks closed by `policy`. The header, schemas, channels
    /// and metadata are flushed to `out` before this returns, so even a recording
    /// killed before its first message keeps them.
    pub fn with_chunks(
        out: W,
        compression: Compression,
        wall_minus_monotonic_ns: i128,
        policy: ChunkPolicy,
    ) -> Result<Self, RecordError> {
        let compression = match compression {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        };
        let mut writer = mcap::WriteOptions::new()
            .compression(compression)
            .profile("")
            .library(concat!("groundstation-record/", env!("CARGO_PKG_VERSION")))
            // The recorder closes chunks itself (`policy`), flushing each: mcap's own
            // closing happens inside a write and leaves the closed chunk in `out`'s
            // buffer, where a kill loses it.
            .chunk_size(None)
            .create(out)
            .map_err(mcap_err("creating the file"))?;
        let no_meta = BTreeMap::new();
        let image_schema = writer
            .add_schema(RAW_IMAGE, "protobuf", &raw_image_descriptor_set())
            .map_err(mcap_err("adding the image schema"))?;
        let pose_schema = writer
            .add_schema(POSE_IN_FRAME, "jsonschema", POSE_IN_FRAME_SCHEMA.as_bytes())
            .map_err(mcap_err("adding the pose schema"))?;
        let stats_schema = writer
            .add_schema(
                "groundstation.PoseStats",
                "jsonschema",
                POSE_STATS_SCHEMA.as_bytes(),
            )
            .map_err(mcap_err("adding the pose-stats schema"))?;
        let command_schema = writer
            .add_schema(COMMAND_SCHEMA_NAME, "jsonschema", COMMAND_SCHEMA.as_bytes())
            .map_err(mcap_err("adding the command schema"))?;
        let mut channel = |schema, topic, enc| {
            writer
                .add_channel(schema, topic, enc, &no_meta)
                .map_err(mcap_err("adding a channel"))
        };
        let image = channel(image_schema, "/camera/image", "protobuf")?;
        let pose = channel(pose_schema, "/pose", "json")?;
        let reference = channel(pose_schema, "/reference", "json")?;
        let stats_channel = channel(stats_schema, "/pose/stats", "json")?;
        let command = channel(command_schema, "/command", "json")?;
        let clock = BTreeMap::from([
            ("stamps".to_string(), "CLOCK_MONOTONIC ns".to_string()),
            (
                "wall_minus_monotonic_ns".to_string(),
                wall_minus_monotonic_ns.to_string(),
            ),
        ]);
        writer
            .write_metadata(&Metadata {
                name: "clock".into(),
                metadata: clock,
            })
            .map_err(mcap_err("writing the clock metadata"))?;
        writer
            .flush()
            .map_err(mcap_err("flushing the file's start"))?;
        Ok(Self {
            writer,
            image,
            pose,
            stats_channel,
            reference,
            command,
            sequence: 0,
            buf: Vec::new(),
            policy,
            open_bytes: 0,
            open_since: None,
            stats: RecordStats::default(),
        })
    }

    fn write(&mut self, channel: u16, log_ns: u64, publish_ns: u64) -> Result<(), RecordError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        let bytes = MESSAGE_RECORD_OVERHEAD + self.buf.len() as u64;
        if self.open_bytes > 0 && self.open_bytes + bytes > self.policy.max_bytes {
            self.close_chunk()?;
        }
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(mcap_err("writing a message"))?;
        self.open_bytes += bytes;
        let since = *self.open_since.get_or_insert(log_ns);
        if self.open_bytes >= self.policy.max_bytes
            || log_ns.saturating_sub(since) >= self.policy.max_age_ns
        {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Closes the open chunk (if any) and flushes the output: from here on a kill
    /// loses none of the messages written so far.
    pub fn close_chunk(&mut self) -> Result<(), RecordError> {
        if self.open_since.take().is_some() {
            self.open_bytes = 0;
            self.writer.flush().map_err(mcap_err("closing a chunk"))?;
        }
        Ok(())
    }

    /// Closes the open chunk if its first message is [`ChunkPolicy::max_age_ns`]
    /// old at `now_ns` (the log-time clock): a chunk does not stay open, losable,
    /// while no message comes.
    pub fn close_stale_chunk(&mut self, now_ns: u64) -> Result<(), RecordError> {
        match self.open_since {
            Some(t) if now_ns.saturating_sub(t) >= self.policy.max_age_ns => self.close_chunk(),
            _ => Ok(()),
        }
    }

    /// Writes one frame (received at `log_ns`); corrupt frames, unknown pixel formats and
    /// payloads shorter than their header says are skipped and counted. Ok(true): written.
    pub fn write_frame(
        &mut self,
        h: &FrameHeader,
        payload: &[u8],
        log_ns: u64,
    ) -> Result<bool, RecordError> {
        let encoding = match h.pixel_format() {
            Some(PixelFormat::Rgb8) => "rgb8",
            Some(PixelFormat::Bgr8) => "bgr8",
            Some(PixelFormat::Mono8) => "mono8",
            Some(PixelFormat::Yuyv) => "yuyv",
            None => "",
        };
        let len = h.expected_len();
        if h.is_corrupt() || encoding.is_empty() || len.is_none_or(|n| n == 0 || payload.len() < n)
        {
            self.stats.frames_skipped += 1;
            return Ok(false);
        }
        let data = &payload[..len.unwrap_or(0)];
        let image = RawImage {
            timestamp: Some(timestamp(h.capture_ns)),
            frame_id: "camera".into(),
            width: h.width,
            height: h.height,
            encoding: encoding.into(),
            step: h.stride,
            data: Vec::new(),
        };
        encode_raw_image(&image, data, &mut self.buf);
        self.write(self.image, log_ns, h.publish_ns)?;
        self.stats.frames += 1;
        Ok(true)
    }

    /// Writes the pose's stats, and the pose itself when it is valid.
    pub fn write_pose(&mut self, p: &PoseMsg, log_ns: u64) -> Result<(), RecordError> {
        to_json("pose stats", &PoseStats::of(p), &mut self.buf)?;
        self.write(self.stats_channel, log_ns, p.publish_ns)?;
        self.stats.poses += 1;
        if p.is_valid() {
            let pose = PoseInFrame::camera_in_target(p.capture_ns, p.position, p.quaternion_wxyz);
            to_json("pose", &pose, &mut self.buf)?;
            self.write(self.pose, log_ns, p.publish_ns)?;
            self.stats.valid_poses += 1;
        }
        Ok(())
    }

    /// Writes a reference pose.
    pub fn write_reference(&mut self, r: &ReferencePose, log_ns: u64) -> Result<(), RecordError> {
        let pose = PoseInFrame::camera_in_target(r.t_ns, r.position, r.quaternion_wxyz);
        to_json("reference", &pose, &mut self.buf)?;
        self.write(self.reference, log_ns, r.publish_ns)?;
        self.stats.references += 1;
        Ok(())
    }

    /// Writes a command of the controller.
    pub fn write_command(&mut self, c: &ControlCommand, log_ns: u64) -> Result<(), RecordError> {
        to_json("command", &CommandJson::of(c), &mut self.buf)?;
        self.write(self.command, log_ns, c.publish_ns)?;
        self.stats.commands += 1;
        Ok(())
    }

    /// Writes the summary and index; hands back the counts and the output.
    pub fn finish(mut self) -> Result<(RecordStats, W), RecordError> {
        self.writer
            .finish()
            .map_err(mcap_err("finishing the file"))?;
        Ok((self.stats, self.writer.into_inner()))
    }
}

/// `v` as JSON into `buf` (cleared).
pub fn to_json<T: serde::Serialize>(
    what: &'static str,
    v: &T,
    buf: &mut Vec<u8>,
) -> Result<(), RecordError> {
    buf.clear();
    serde_json::to_writer(&mut *buf, v).map_err(|source| RecordError::Json { what, source })
}

/// The stats of one pose message, for Foxglove's plots.
#[derive(Debug, serde::Serialize)]
struct PoseStats {
    timestamp: crate::foxglove::Time,
    frame_sequence: u64,
    valid: bool,
    reason: u16,
    frames_dropped: u32,
    capture_to_pose_ms: f64,
    estimation_ms: f64,
    sigma: [f64; 6],
}

impl PoseStats {
    fn of(p: &PoseMsg) -> Self {
        let ms = |a: u64, b: u64| b.saturating_sub(a) as f64 / 1e6;
        PoseStats {
            timestamp: crate::foxglove::Time::from_ns(p.capture_ns),
            frame_sequence: p.frame_sequence,
            valid: p.is_valid(),
            reason: p.reason,
            frames_dropped: p.frames_dropped,
            capture_to_pose_ms: ms(p.capture_ns, p.publish_ns),
            estimation_ms: ms(p.estimate_start_ns, p.estimate_end_ns),
            sigma: if p.has_sigma != 0 { p.sigma } else { [0.0; 6] },
        }
    }
}

const POSE_STATS_SCHEMA: &str = r#"{
  "title": "groundstation.PoseStats",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "frame_sequence": {"type": "integer"},
    "valid": {"type": "boolean"},
    "reason": {"type": "integer", "description": "estimator Reason code when not valid"},
    "frames_dropped": {"type": "integer"},
    "capture_to_pose_ms": {"type": "number"},
    "estimation_ms": {"type": "number"},
    "sigma": {"type": "array", "items": {"type": "number"}, "description": "1-sigma x, y, z (m), roll, pitch, yaw (rad)"}
  }
}"#;

/// Frames this recorder's subscription missed (its queue overflowed while it wrote).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Missed {
    pub frames: u64,
    pub poses: u64,
}

/// Records the services of `bus` into `out` until `duration` passed (if given) or a
/// termination signal arrives; the file is finished (index, summary) either way.
/// Killed instead, the file holds every chunk closed so far ([`ChunkPolicy`]) and
/// needs `record --recover` to get its summary and footer.
pub fn record_live(
    bus: &shm_config::Bus,
    out: &std::path::Path,
    compression: Compression,
    duration: Option<std::time::Duration>,
) -> anyhow::Result<(RecordStats, Missed)> {
    use anyhow::{anyhow, Context};
    use iceoryx2::prelude::*;
    use shm_config::monotonic_ns;

    let names = bus.names().clone();
    let frames = bus.frames()?;
    let poses = bus.poses()?;
    let refs = bus.references()?;
    let controls = bus.controls()?;
    let frame_sub = bus.frame_subscriber(&frames)?;
    let pose_sub = poses
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("subscribing to poses: {e:?}"))?;
    let ref_sub = refs
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("subscribing to references: {e:?}"))?;
    let command_sub = controls
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("subscribing to commands: {e:?}"))?;
    let listeners = [
        bus.listener(&bus.event(&names.frames_event)?)?,
        bus.listener(&bus.event(&names.poses_event)?)?,
        bus.listener(&bus.event(&names.reference_event)?)?,
        bus.listener(&bus.event(&names.control_event)?)?,
    ];
    let waitset = WaitSetBuilder::new()
        .create::<shm_config::bus::Ipc>()
        .map_err(|e| anyhow!("creating the WaitSet: {e:?}"))?;
    let mut guards = Vec::new();
    for l in &listeners {
        guards.push(
            waitset
                .attach_notification(l)
                .map_err(|e| anyhow!("attaching a listener: {e:?}"))?,
        );
    }
    let tick = waitset
        .attach_interval(std::time::Duration::from_millis(200))
        .map_err(|e| anyhow!("attaching the tick: {e:?}"))?;

    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let wall_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    let offset = wall_ns - i128::from(monotonic_ns());
    let mut rec = Recorder::new(
        std::io::BufWriter::with_capacity(1 << 20, file),
        compression,
        offset,
    )?;
    let start = std::time::Instant::now();
    let (mut frame_seq, mut pose_seq): (Option<u64>, Option<u64>) = (None, None);
    let mut missed = Missed::default();
    let mut failure: Option<RecordError> = None;
    let gap = |last: &mut Option<u64>, seq: u64| -> u64 {
        let g = match *last {
            Some(l) if seq > l => seq - l - 1,
            _ => 0,
        };
        *last = Some(seq);
        g
    };

    let result = shm_config::wake::wait_and_process(&waitset, |id| {
        for l in &listeners {
            let _ = l.try_wait(|_| {});
        }
        let mut step = || -> Result<(), RecordError> {
            while let Ok(Some(s)) = frame_sub.receive() {
                missed.frames += gap(&mut frame_seq, s.user_header().sequence);
                rec.write_frame(s.user_header(), s.payload(), monotonic_ns())?;
            }
            while let Ok(Some(s)) = pose_sub.receive() {
                let p = *s.payload();
                // Poses skip the frames the estimator skipped: only count the rest.
                let g = gap(&mut pose_seq, p.frame_sequence);
                missed.poses += g.saturating_sub(u64::from(p.frames_dropped));
                rec.write_pose(&p, monotonic_ns())?;
            }
            while let Ok(Some(s)) = ref_sub.receive() {
                rec.write_reference(s.payload(), monotonic_ns())?;
            }
            while let Ok(Some(s)) = command_sub.receive() {
                rec.write_command(s.payload(), monotonic_ns())?;
            }
            Ok(())
        };
        if let Err(e) = step() {
            failure = Some(e);
            return CallbackProgression::Stop;
        }
        if id.has_event_from(&tick) {
            if let Err(e) = rec.close_stale_chunk(monotonic_ns()) {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
            if duration.is_some_and(|d| start.elapsed() >= d) {
                return CallbackProgression::Stop;
            }
        }
        CallbackProgression::Continue
    });
    drop(guards);
    let (stats, mut w) = rec.finish()?;
    std::io::Write::flush(&mut w).with_context(|| format!("writing {}", out.display()))?;
    if let Some(e) = failure {
        return Err(anyhow::Error::new(e).context(format!("recording into {}", out.display())));
    }
    result.map_err(|e| anyhow!("waiting for samples: {e:?}"))?;
    Ok((stats, missed))
}

#[cfg(test)]
#[path = "record_tests.rs"]
mod tests;
