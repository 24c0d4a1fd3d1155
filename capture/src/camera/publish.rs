//! One camera buffer -> one frame sample, converted straight into shared memory.
//!
//! The sample is loaned first and the conversion writes into it, so the frame is
//! touched once between the driver's buffer and the estimator. A buffer that cannot be
//! converted (a torn JPEG, a short read) is still published, flagged corrupt with an
//! empty payload: its sequence number is accounted for and the estimator sees the hole
//! instead of a silent gap. Every send is followed by a notification on the frame event.

use super::convert::{rgb_len, yuyv_to_rgb, ConvertError, MjpgDecoder, YuvRange};
use super::CameraFormat;
use shm_config::bus::{Bus, EventNotifier, FramePublisher};
use shm_config::messages::{FrameHeader, PixelFormat, FRAME_FLAG_CORRUPT};
use shm_config::monotonic_ns;

/// A failure of the frame sink.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    #[error(transparent)]
    Bus(#[from] shm_config::BusError),
    #[error(
        "a {width}x{height} RGB frame needs {need} bytes, services.max_frame_bytes is {limit}"
    )]
    TooLarge {
        width: u32,
        height: u32,
        need: usize,
        limit: usize,
    },
    #[error(transparent)]
    Geometry(#[from] ConvertError),
    #[error("frame service: {0}")]
    Send(String),
}

/// One buffer as the driver handed it out.
#[derive(Debug, Clone, Copy)]
pub struct CameraBuffer<'a> {
    /// The bytes the driver filled (`bytesused`).
    pub data: &'a [u8],
    /// CLOCK_MONOTONIC ns of the exposure (the driver's stamp), or of the dequeue.
    pub capture_ns: u64,
    /// The driver's frame counter: a jump is a frame the driver dropped.
    pub driver_sequence: u32,
    /// The driver flagged the buffer as corrupt (V4L2_BUF_FLAG_ERROR).
    pub driver_error: bool,
}

/// Counts of a sink's life.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SinkStats {
    pub published: u64,
    pub corrupt: u64,
    /// Frames the driver dropped (gaps in its sequence).
    pub driver_dropped: u64,
    /// Last conversion error, for the periodic status line.
    pub last_error_frame: Option<u64>,
}

/// Publishes camera buffers as RGB8 frames.
pub struct FrameSink {
    publisher: FramePublisher,
    notifier: EventNotifier,
    decoder: MjpgDecoder,
    format: CameraFormat,
    width: u32,
    height: u32,
    /// Bytes per row of the driver's YUYV buffers (0: packed).
    stride: usize,
    range: YuvRange,
    sequence: u64,
    last_driver_sequence: Option<u32>,
    pub stats: SinkStats,
}

impl FrameSink {
    /// Opens the frame service and its event on `bus` for frames of this geometry.
    pub fn new(
        bus: &Bus,
        format: CameraFormat,
        width: u32,
        height: u32,
        stride: usize,
        range: YuvRange,
    ) -> Result<Self, SinkError> {
        let need = rgb_len(width, height)?;
        let limit = bus.limits().max_frame_bytes;
        if need > limit {
            return Err(SinkError::TooLarge {
                width,
                height,
                need,
                limit,
            });
        }
        let service = bus.frames()?;
        let publisher = bus.frame_publisher(&service)?;
        let event = bus.event(&bus.names().frames_event)?;
        let notifier = bus.notifier(&event)?;
        Ok(Self {
            publisher,
            notifier,
            decoder: MjpgDecoder::default(),
            format,
            width,
            height,
            stride,
            range,
            sequence: 0,
            last_driver_sequence: None,
            stats: SinkStats::default(),
        })
    }

    fn header(&self, capture_ns: u64, flags: u32) -> FrameHeader {
        FrameHeader {
            sequence: self.sequence,
            capture_ns,
            publish_ns: 0,
            source_t_ns: capture_ns,
            source_index: self.sequence,
            width: self.width,
            height: self.height,
            stride: self.width * 3,
            pixel_format: PixelFormat::Rgb8 as u32,
            flags,
            _reserved: 0,
        }
    }

    /// Converts and publishes one buffer; Ok even when the buffer was corrupt (then a
    /// corrupt-flagged empty frame goes out). Err only when the frame service fails.
    pub fn publish(&mut self, buf: &CameraBuffer) -> Result<(), SinkError> {
        if let Some(last) = self.last_driver_sequence {
            let gap = buf.driver_sequence.wrapping_sub(last).wrapping_sub(1);
            // A huge "gap" is the driver restarting its counter, not a drop.
            if gap < 1 << 20 {
                self.stats.driver_dropped += u64::from(gap);
            }
        }
        self.last_driver_sequence = Some(buf.driver_sequence);

        let converted = if buf.driver_error {
            Err(ConvertError::Jpeg(
                "the driver flagged the buffer as corrupt".into(),
            ))
        } else {
            self.convert_and_send(buf)?
        };
        match converted {
            Ok(()) => self.stats.published += 1,
            Err(
                ConvertError::Jpeg(_)
                | ConvertError::JpegSize { .. }
                | ConvertError::ShortInput { .. },
            ) => {
                self.send_corrupt(buf.capture_ns)?;
                self.stats.corrupt += 1;
                self.stats.last_error_frame = Some(self.sequence);
            }
            Err(e) => return Err(SinkError::Geometry(e)),
        }
        self.sequence += 1;
        self.notifier
            .notify()
            .map_err(|e| SinkError::Send(format!("notifying the frame event: {e:?}")))?;
        Ok(())
    }

    /// Outer error: the frame service failed. Inner error: the buffer could not be
    /// converted; nothing was sent and the loan went back to the pool.
    fn convert_and_send(
        &mut self,
        buf: &CameraBuffer,
    ) -> Result<Result<(), ConvertError>, SinkError> {
        let len = rgb_len(self.width, self.height)?;
        let header = self.header(buf.capture_ns, 0);
        let bus_err =
            |what: &str, e: &dyn std::fmt::Debug| SinkError::Send(format!("{what}: {e:?}"));
        match self.format {
            CameraFormat::Yuyv => {
                let mut sample = self
                    .publisher
                    .loan_slice_uninit(len)
                    .map_err(|e| bus_err("loaning a frame sample", &e))?;
                let (w, h, stride, range) = (self.width, self.height, self.stride, self.range);
                if let Err(e) = yuyv_to_rgb(buf.data, w, h, stride, range, sample.payload_mut()) {
                    return Ok(Err(e));
                }
                // SAFETY: yuyv_to_rgb succeeded, so it wrote all `len` = w*h*3 bytes of
                // the payload, whose length is exactly `len`.
                let mut sample = unsafe { sample.assume_init() };
                *sample.user_header_mut() = FrameHeader {
                    publish_ns: monotonic_ns(),
                    ..header
                };
                sample.send().map_err(|e| bus_err("sending a frame", &e))?;
            }
            CameraFormat::Mjpg => {
                // The JPEG decoder writes through `&mut [u8]`: loan initialised memory.
                let mut sample = self
                    .publisher
                    .loan_slice(len)
                    .map_err(|e| bus_err("loaning a frame sample", &e))?;
                let (w, h) = (self.width, self.height);
                if let Err(e) = self
                    .decoder
                    .decode_into(buf.data, w, h, sample.payload_mut())
                {
                    return Ok(Err(e));
                }
                *sample.user_header_mut() = FrameHeader {
                    publish_ns: monotonic_ns(),
                    ..header
                };
                sample.send().map_err(|e| bus_err("sending a frame", &e))?;
            }
        }
        Ok(Ok(()))
    }

    fn send_corrupt(&mut self, capture_ns: u64) -> Result<(), SinkError> {
        let mut sample = self
            .publisher
            .loan_slice(0)
            .map_err(|e| SinkError::Send(format!("{e:?}")))?;
        *sample.user_header_mut() = FrameHeader {
            publish_ns: monotonic_ns(),
            ..self.header(capture_ns, FRAME_FLAG_CORRUPT)
        };
        sample
            .send()
            .map_err(|e| SinkError::Send(format!("{e:?}")))?;
        Ok(())
    }
}

#[cfg(test)]
#[path = "publish_tests.rs"]
mod tests;
