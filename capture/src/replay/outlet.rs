//! The frame source's side of the bus: frames (zero-copy), their event, and the
//! reference poses that go with them. Shared by every publisher of recorded or
//! rendered frames (replay, `synth live`), so they stamp and publish alike.

use std::time::Duration;

use anyhow::Context;
use estimator::Pose;
use iceoryx2::prelude::*;
use shm_config::bus::{Bus, EventNotifier, FramePublisher, FrameService, MessagePublisher};
use shm_config::messages::{FRAME_FLAG_CORRUPT, FRAME_FLAG_LOOPED};
use shm_config::{clock, FrameHeader, PixelFormat, ReferencePose, ReferenceSource};

/// How long a source that finished keeps its ports open. A sample still queued for
/// a subscriber lives in this process's shared memory, which goes when the process
/// exits; a subscriber that reads on a tick (the launcher drains references every
/// 20 ms, a monitor every report) must get the last frame and reference first.
pub const END_LINGER: Duration = Duration::from_millis(300);

/// Where a frame came from in its recording.
#[derive(Debug, Clone, Copy)]
pub struct FrameMeta {
    pub source_index: u64,
    pub source_t_ns: u64,
    pub looped: bool,
    /// When the frame was exposed, if known before it is sent (a synthetic camera
    /// following a vehicle renders the pose the vehicle had then); None: at sending.
    pub exposure_ns: Option<u64>,
}

/// Publishes frames and reference poses; counts sequences.
pub struct FrameOutlet {
    service: FrameService,
    publisher: FramePublisher,
    notifier: EventNotifier,
    references: MessagePublisher<ReferencePose>,
    reference_notifier: EventNotifier,
    sequence: u64,
    reference_sequence: u64,
    /// Largest frame the service takes, bytes (`services.max_frame_bytes`).
    max_frame_bytes: usize,
    /// Names the publishing process in messages.
    who: &'static str,
}

/// What happened to one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sent {
    /// Published with its pixels; the sequence number.
    Frame(u64),
    /// Published flagged corrupt with an empty payload.
    Corrupt(u64),
}

impl FrameOutlet {
    /// Opens the frame, frame-event, reference and reference-event ports; `who`
    /// names the process in messages.
    pub fn open(bus: &Bus, who: &'static str) -> anyhow::Result<Self> {
        let service = bus.frames()?;
        let publisher = bus.frame_publisher(&service)?;
        let notifier = bus.notifier(&bus.event(&bus.names().frames_event)?)?;
        let refs = bus.references()?;
        let references = refs
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("creating the reference publisher: {e:?}"))?;
        let reference_notifier = bus.notifier(&bus.event(&bus.names().reference_event)?)?;
        Ok(Self {
            service,
            publisher,
            notifier,
            references,
            reference_notifier,
            sequence: 0,
            reference_sequence: 0,
            max_frame_bytes: bus.limits().max_frame_bytes,
            who,
        })
    }

    /// Subscribers currently connected to the frame service.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Waits, up to `timeout`, for an estimator: a pose publisher (it subscribes to
    /// frames before it publishes poses) and a frame subscriber. Then the first frame
    /// is not lost to a process still starting. Returns `false` when it gave up (it
    /// then starts anyway) or a termination signal came.
    pub fn wait_for_estimator(&self, bus: &Bus, timeout: Duration) -> anyhow::Result<bool> {
        let poses = bus.poses()?;
        let until = clock::monotonic_ns() + timeout.as_nanos() as u64;
        while poses.dynamic_config().number_of_publishers() == 0 || self.subscribers() == 0 {
            if clock::monotonic_ns() > until {
                eprintln!(
                    "{}: no estimator after {timeout:?}; starting anyway",
                    self.who
                );
                return Ok(false);
            }
            // Start-up only: a short sleep, not part of the frame path.
            if bus.node().wait(Duration::from_millis(5)).is_err() {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Connects to the subscribers there are now (maps their queues), so the first
    /// frame does not pay for it between its capture stamp and its send.
    pub fn connect(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let frames = self.publisher.update_connections();
        let refs = self.references.update_connections();
        if let Err(e) = frames.and(refs) {
            eprintln!("{}: connecting to the subscribers: {e:?}", self.who);
        }
    }

    /// Loans `len` bytes, lets `fill` write the RGB8 pixels (`width` x `height`),
    /// waits for `deadline_ns` (absolute monotonic; `None`: now), stamps the capture
    /// time, publishes `truth` as reference at that time, then sends the frame and
    /// notifies. A `fill` error, or a frame larger than the frame service's
    /// `max_frame_bytes` (one 1080p frame in a VGA set), publishes the frame flagged
    /// corrupt instead: one bad frame is counted and passed, it does not end the
    /// source (which the supervisor would restart at frame 0, for ever).
    pub fn send<E: std::fmt::Display>(
        &mut self,
        (width, height): (u32, u32),
        meta: FrameMeta,
        deadline_ns: Option<u64>,
        truth: Option<&Pose>,
        fill: impl FnOnce(&mut [u8]) -> Result<(), E>,
    ) -> anyhow::Result<Sent> {
        let filled = match too_large(width, height, self.max_frame_bytes) {
            Some(why) => Err(why),
            None => {
                let len = width as usize * height as usize * 3;
                let sample = self
                    .publisher
                    .loan_slice_uninit(len)
                    .map_err(|e| anyhow::anyhow!("loaning a {len}-byte frame: {e:?}"))?;
                // Zero-initialised once, then written in place by the decoder or a copy.
                let mut sample = sample.write_from_fn(|_| 0u8);
                match fill(sample.payload_mut()) {
                    Ok(()) => Ok(sample),
                    Err(e) => Err(e.to_string()),
                }
            }
        };
        let sequence = self.sequence;
        self.sequence += 1;
        let mut flags = if meta.looped { FRAME_FLAG_LOOPED } else { 0 };
        if let Err(why) = &filled {
            eprintln!(
                "{}: frame {} published empty, flagged corrupt: {why}",
                self.who, meta.source_index
            );
            flags |= FRAME_FLAG_CORRUPT;
        }
        if let Some(d) = deadline_ns {
            clock::sleep_until_ns(d);
        }
        let capture_ns = meta.exposure_ns.unwrap_or_else(clock::monotonic_ns);
        if let Some(pose) = truth {
            self.publish_reference(pose, capture_ns)?;
        }
        let mut header = FrameHeader {
            sequence,
            capture_ns,
            publish_ns: 0,
            source_t_ns: meta.source_t_ns,
            source_index: meta.source_index,
            width,
            height,
            stride: width * 3,
            pixel_format: PixelFormat::Rgb8 as u32,
            flags,
            _reserved: 0,
        };
        let corrupt = filled.is_err();
        if let Ok(mut sample) = filled {
            header.publish_ns = clock::monotonic_ns();
            *sample.user_header_mut() = header;
            sample
                .send()
                .map_err(|e| anyhow::anyhow!("sending frame {sequence}: {e:?}"))?;
        } else {
            header.width = 0;
            header.height = 0;
            header.stride = 0;
            let empty = self
                .publisher
                .loan_slice_uninit(0)
                .map_err(|e| anyhow::anyhow!("loaning an empty frame: {e:?}"))?;
            let mut empty = empty.write_from_fn(|_| 0u8);
            header.publish_ns = clock::monotonic_ns();
            *empty.user_header_mut() = header;
            empty
                .send()
                .map_err(|e| anyhow::anyhow!("sending frame {sequence}: {e:?}"))?;
        }
        self.notifier
            .notify()
            .map_err(|e| anyhow::anyhow!("notifying frame {sequence}: {e:?}"))?;
        Ok(if corrupt {
            Sent::Corrupt(sequence)
        } else {
            Sent::Frame(sequence)
        })
    }

    fn publish_reference(&mut self, pose: &Pose, t_ns: u64) -> anyhow::Result<()> {
        let p = pose.position;
        let msg = ReferencePose {
            sequence: self.reference_sequence,
            t_ns,
            publish_ns: clock::monotonic_ns(),
            position: [p.x, p.y, p.z],
            quaternion_wxyz: pose.wxyz(),
            source: ReferenceSource::Truth as u32,
            ..ReferencePose::default()
        };
        self.reference_sequence += 1;
        self.references
            .send_copy(msg)
            .map_err(|e| anyhow::anyhow!("sending a reference pose: {e:?}"))
            .context("reference service")?;
        let _ = self.reference_notifier.notify();
        Ok(())
    }

    /// Keeps the ports open for [`END_LINGER`] after the last frame (a termination
    /// signal ends it early).
    pub fn linger(&self, bus: &Bus) {
        let _ = bus.node().wait(END_LINGER);
    }

    /// Frames handed out so far (corrupt ones included).
    pub fn sequence(&self) -> u64 {
        self.sequence
    }
}

/// Why a `width` x `height` RGB8 frame does not fit a frame service of `max_bytes`
/// a sample, or `None` when it does.
fn too_large(width: u32, height: u32, max_bytes: usize) -> Option<String> {
    let bytes = u64::from(width)
        .saturating_mul(u64::from(height))
        .saturating_mul(3);
    (bytes > max_bytes as u64).then(|| {
        format!(
            "a {width}x{height} RGB8 frame needs {bytes} bytes, the frame service holds \
             {max_bytes} (services.max_frame_bytes)"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::too_large;

    #[test]
    fn a_frame_larger_than_the_service_is_named_with_both_sizes() {
        assert_eq!(too_large(640, 480, 640 * 480 * 3), None);
        let why = too_large(1920, 1080, 640 * 480 * 3).unwrap();
        assert!(why.contains("1920x1080") && why.contains("6220800") && why.contains("921600"));
        // No overflow on absurd sizes.
        assert!(too_large(u32::MAX, u32::MAX, usize::MAX >> 1).is_some());
    }
}
