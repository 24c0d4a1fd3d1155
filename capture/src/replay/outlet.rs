//! The frame source's side of the bus: frames (zero-copy), their event, and the
//! reference poses that go with them.

use anyhow::Context;
use estimator::Pose;
use iceoryx2::prelude::*;
use shm_config::bus::{Bus, EventNotifier, FramePublisher, FrameService, MessagePublisher};
use shm_config::messages::{FRAME_FLAG_CORRUPT, FRAME_FLAG_LOOPED};
use shm_config::{clock, FrameHeader, PixelFormat, ReferencePose, ReferenceSource};

/// Where a frame came from in its recording.
#[derive(Debug, Clone, Copy)]
pub struct FrameMeta {
    pub source_index: u64,
    pub source_t_ns: u64,
    pub looped: bool,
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
    pub fn open(bus: &Bus) -> anyhow::Result<Self> {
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
        })
    }

    /// Subscribers currently connected to the frame service.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Loans `len` bytes, lets `fill` write the RGB8 pixels (`width` x `height`),
    /// waits for `deadline_ns` (absolute monotonic; `None`: now), stamps the capture
    /// time, publishes `truth` as reference at that time, then sends the frame and
    /// notifies. A `fill` error publishes the frame flagged corrupt instead.
    pub fn send<E: std::fmt::Display>(
        &mut self,
        (width, height): (u32, u32),
        meta: FrameMeta,
        deadline_ns: Option<u64>,
        truth: Option<&Pose>,
        fill: impl FnOnce(&mut [u8]) -> Result<(), E>,
    ) -> anyhow::Result<Sent> {
        let len = width as usize * height as usize * 3;
        let sample = self.publisher.loan_slice_uninit(len).map_err(|e| {
            anyhow::anyhow!(
                "loaning a {len}-byte frame: {e:?} (services.max_frame_bytes too small?)"
            )
        })?;
        // Zero-initialised once, then written in place by the decoder or a copy.
        let mut sample = sample.write_from_fn(|_| 0u8);
        let filled = fill(sample.payload_mut());
        let sequence = self.sequence;
        self.sequence += 1;
        let mut flags = if meta.looped { FRAME_FLAG_LOOPED } else { 0 };
        let corrupt = match filled {
            Ok(()) => false,
            Err(e) => {
                eprintln!("replay: frame {} skipped: {e}", meta.source_index);
                flags |= FRAME_FLAG_CORRUPT;
                true
            }
        };
        if let Some(d) = deadline_ns {
            clock::sleep_until_ns(d);
        }
        let capture_ns = clock::monotonic_ns();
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
        if corrupt {
            drop(sample);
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
        } else {
            header.publish_ns = clock::monotonic_ns();
            *sample.user_header_mut() = header;
            sample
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
            _reserved: 0,
        };
        self.reference_sequence += 1;
        self.references
            .send_copy(msg)
            .map_err(|e| anyhow::anyhow!("sending a reference pose: {e:?}"))
            .context("reference service")?;
        let _ = self.reference_notifier.notify();
        Ok(())
    }

    /// Frames handed out so far (corrupt ones included).
    pub fn sequence(&self) -> u64 {
        self.sequence
    }
}
