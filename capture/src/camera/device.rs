//! The V4L2 device: open, negotiate format and rate, stream mmap buffers into the sink.
//!
//! Built only with the `v4l` feature (the v4l crate's bindings need libclang). The
//! driver may adjust any setting; the camera refuses to run on a format or size other
//! than asked for (the estimator's calibration is for one image size) and says what the
//! device offers instead. Frame stamps are the driver's, when it declares them
//! CLOCK_MONOTONIC (UVC does: start of exposure), else the dequeue time.

use super::convert::YuvRange;
use super::publish::{CameraBuffer, FrameSink, SinkError, SinkStats};
use super::CameraSettings;
use shm_config::monotonic_ns;
use shm_config::Bus;
use std::io;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use v4l::buffer::{Flags, Type};
use v4l::format::Quantization;
use v4l::io::traits::CaptureStream;
use v4l::prelude::*;
use v4l::video::capture::Parameters;
use v4l::video::Capture;
use v4l::{Format, FourCC, Fraction};

/// A camera failure, naming the device.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    #[error("no V4L2 camera at {path} (is it plugged in? `ls /dev/video*` lists the devices)")]
    NoDevice { path: PathBuf, source: io::Error },
    #[error("{path}: {what}: {source}")]
    Io {
        path: PathBuf,
        what: &'static str,
        source: io::Error,
    },
    #[error("{path} cannot capture {want}; it offers: {offers}")]
    Format {
        path: PathBuf,
        want: String,
        offers: String,
    },
    #[error(transparent)]
    Sink(#[from] SinkError),
}

/// An opened, configured camera.
pub struct OpenCamera {
    device: Device,
    path: PathBuf,
    /// The format the driver agreed to.
    pub format: Format,
    /// Frame rate the driver agreed to.
    pub fps: f64,
}

impl OpenCamera {
    /// The device, for its controls ([`super::device_controls`]).
    pub fn device(&self) -> &Device {
        &self.device
    }
}

fn offers(dev: &Device) -> String {
    let Ok(formats) = dev.enum_formats() else {
        return "(the device lists no formats)".into();
    };
    let mut out = Vec::new();
    for f in formats {
        let sizes = dev
            .enum_framesizes(f.fourcc)
            .map(|s| {
                s.into_iter()
                    .flat_map(|fs| fs.size.to_discrete())
                    .map(|d| format!("{}x{}", d.width, d.height))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_default();
        out.push(format!("{} [{sizes}]", f.fourcc));
    }
    out.join("; ")
}

/// Opens `s.device` and sets its format and rate.
pub fn open(s: &CameraSettings) -> Result<OpenCamera, DeviceError> {
    let path = s.device.clone();
    if !path.exists() {
        return Err(DeviceError::NoDevice {
            path,
            source: io::Error::from(io::ErrorKind::NotFound),
        });
    }
    let device = Device::with_path(&path).map_err(|source| DeviceError::NoDevice {
        path: path.clone(),
        source,
    })?;
    let io_err = |what| {
        let path = path.clone();
        move |source| DeviceError::Io { path, what, source }
    };
    let want = Format::new(s.width, s.height, FourCC::new(&s.format.fourcc()));
    let format = device
        .set_format(&want)
        .map_err(io_err("setting the format"))?;
    if format.fourcc != want.fourcc || format.width != s.width || format.height != s.height {
        return Err(DeviceError::Format {
            path: path.clone(),
            want: format!("{} {}x{}", s.format.name(), s.width, s.height),
            offers: offers(&device),
        });
    }
    // Interval = 1/fps s, as a fraction in ms resolution.
    let interval = Fraction::new(1000, (s.fps * 1000.0).round().max(1.0) as u32);
    let params = device
        .set_params(&Parameters::new(interval))
        .map_err(io_err("setting the frame rate"))?;
    let fps = if params.interval.numerator > 0 {
        f64::from(params.interval.denominator) / f64::from(params.interval.numerator)
    } else {
        s.fps
    };
    Ok(OpenCamera {
        device,
        path,
        format,
        fps,
    })
}

/// Streams frames into the frame service until `frames` were published, `duration`
/// passed, or a termination signal arrived; `status` is called about once a second.
pub fn run(
    cam: &OpenCamera,
    s: &CameraSettings,
    bus: &Bus,
    frames: Option<u64>,
    duration: Option<Duration>,
    mut status: impl FnMut(&SinkStats),
) -> Result<SinkStats, DeviceError> {
    let range = match cam.format.quantization {
        Quantization::FullRange => YuvRange::Full,
        _ => YuvRange::Limited,
    };
    let stride = cam.format.stride as usize;
    let mut sink = FrameSink::new(bus, s.format, s.width, s.height, stride, range)?;
    let io_err = |what| {
        let path = cam.path.clone();
        move |source| DeviceError::Io { path, what, source }
    };
    let mut stream = MmapStream::with_buffers(&cam.device, Type::VideoCapture, s.buffers)
        .map_err(io_err("mapping the capture buffers"))?;
    // Wake up regularly even without frames, to notice a termination request.
    stream.set_timeout(Duration::from_millis(500));
    let start = Instant::now();
    let mut last_status = start;
    let outcome = loop {
        if bus.node().wait(Duration::ZERO).is_err()
            || frames.is_some_and(|n| sink.stats.published + sink.stats.corrupt >= n)
            || duration.is_some_and(|d| start.elapsed() >= d)
        {
            break Ok(());
        }
        match stream.next() {
            Ok((buf, meta)) => {
                let monotonic = meta.flags.contains(Flags::TIMESTAMP_MONOTONIC);
                let capture_ns = if monotonic {
                    (meta.timestamp.sec as u64) * 1_000_000_000
                        + (meta.timestamp.usec as u64) * 1_000
                } else {
                    monotonic_ns()
                };
                let used = (meta.bytesused as usize).min(buf.len());
                let frame = CameraBuffer {
                    data: &buf[..used],
                    capture_ns,
                    driver_sequence: meta.sequence,
                    driver_error: meta.flags.contains(Flags::ERROR),
                };
                if let Err(e) = sink.publish(&frame) {
                    break Err(DeviceError::Sink(e));
                }
            }
            Err(e) if e.kind() == io::ErrorKind::TimedOut => {}
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(source) => {
                break Err(DeviceError::Io {
                    path: cam.path.clone(),
                    what: "dequeuing a frame",
                    source,
                })
            }
        }
        if last_status.elapsed() >= Duration::from_secs(1) {
            last_status = Instant::now();
            status(&sink.stats);
        }
    };
    // The v4l stream panics in Drop when STREAMOFF fails (other than for an unplugged
    // device): stop it here and, if that fails, leak it rather than abort the process.
    if v4l::io::traits::Stream::stop(&mut stream).is_err() {
        std::mem::forget(stream);
    }
    outcome.map(|()| sink.stats)
}
