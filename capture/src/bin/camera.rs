//! `camera`: a V4L2 camera as the frame source of a process set (YUYV or MJPG from the
//! device, RGB8 frames on the frame service). Needs the `v4l` cargo feature.

use anyhow::Result;
use capture::camera::{CameraFormat, CameraSettings};
use clap::Parser;
use shm_config::config::SystemConfig;
use shm_config::names::Prefix;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "camera",
    version,
    about = "Publish a V4L2 camera's frames (YUYV or MJPG, converted to RGB8) on the frame service.",
    after_help = "Settings come from the config's [source] (kind = \"v4l\") and flags override them.\n\
        Examples:\n  camera --device /dev/video0 --width 640 --height 480 --fps 30 --format yuyv\n  \
        camera --config groundstation.toml --frames 300"
)]
struct Cli {
    /// System config (its [source] kind = "v4l" gives device, size, fps, format).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
    #[arg(long)]
    device: Option<PathBuf>,
    #[arg(long)]
    width: Option<u32>,
    #[arg(long)]
    height: Option<u32>,
    #[arg(long)]
    fps: Option<f64>,
    /// Pixel format asked of the camera: yuyv or mjpg.
    #[arg(long)]
    format: Option<CameraFormat>,
    /// Driver buffers (2..=32).
    #[arg(long, default_value_t = 4)]
    buffers: u32,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long = "for", value_name = "SECONDS")]
    duration: Option<f64>,
}

fn main() -> ExitCode {
    let opened = match setup(Cli::parse()) {
        Ok(o) => o,
        Err(e) => {
            // A bad config or a missing device: restarting cannot help.
            eprintln!("camera: {e:#}");
            return ExitCode::from(shm_config::EXIT_SETUP);
        }
    };
    match stream(opened) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("camera: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// What setup hands the frame loop: the settings, the open device and the bus.
/// (Without the `v4l` feature setup never succeeds, so nothing reads them.)
#[cfg_attr(not(feature = "v4l"), allow(dead_code))]
struct Opened {
    settings: CameraSettings,
    frames: Option<u64>,
    duration: Option<std::time::Duration>,
    device: Device,
    bus: shm_config::Bus,
}

/// The settings: the config's v4l source, each flag overriding its value.
fn settings(cli: &Cli, cfg: &SystemConfig) -> Result<CameraSettings> {
    let base = match CameraSettings::from_source(&cfg.source) {
        Some(s) => s.map_err(anyhow::Error::msg)?,
        None => CameraSettings {
            device: "/dev/video0".into(),
            width: 640,
            height: 480,
            fps: 30.0,
            format: CameraFormat::Yuyv,
            buffers: 4,
        },
    };
    let s = CameraSettings {
        device: cli.device.clone().unwrap_or(base.device),
        width: cli.width.unwrap_or(base.width),
        height: cli.height.unwrap_or(base.height),
        fps: cli.fps.unwrap_or(base.fps),
        format: cli.format.unwrap_or(base.format),
        buffers: cli.buffers,
    };
    s.validate().map_err(anyhow::Error::msg)?;
    Ok(s)
}

fn setup(cli: Cli) -> Result<Opened> {
    let cfg = match &cli.config {
        Some(p) => SystemConfig::load(p)?,
        None => SystemConfig::embedded_default(),
    };
    let settings = settings(&cli, &cfg)?;
    let duration = match cli.duration {
        Some(v) if v.is_finite() && v > 0.0 && v < 1e7 => {
            Some(std::time::Duration::from_secs_f64(v))
        }
        Some(v) => anyhow::bail!("--for must be a positive number of seconds, got {v}"),
        None => None,
    };
    let prefix = cli.prefix.clone().unwrap_or_else(|| cfg.prefix());
    let device = open_device(&settings)?;
    eprintln!(
        "camera: {} {} {}x{} -> process set `{prefix}`",
        settings.device.display(),
        settings.format.name(),
        settings.width,
        settings.height,
    );
    let bus = shm_config::Bus::new(&prefix, &cfg.services, "camera")?;
    Ok(Opened {
        settings,
        frames: cli.frames,
        duration,
        device,
        bus,
    })
}

#[cfg(feature = "v4l")]
type Device = capture::camera::device::OpenCamera;

#[cfg(feature = "v4l")]
fn open_device(s: &CameraSettings) -> Result<Device> {
    Ok(capture::camera::device::open(s)?)
}

#[cfg(feature = "v4l")]
fn stream(o: Opened) -> Result<()> {
    eprintln!("camera: streaming at {:.1} fps", o.device.fps);
    let stats =
        capture::camera::device::run(&o.device, &o.settings, &o.bus, o.frames, o.duration, |st| {
            eprintln!(
                "camera: {} frames, {} corrupt, {} dropped by the driver",
                st.published, st.corrupt, st.driver_dropped
            )
        })?;
    println!(
        "camera: published {} frames ({} corrupt), driver dropped {}",
        stats.published, stats.corrupt, stats.driver_dropped
    );
    Ok(())
}

/// Without the `v4l` feature there is no device to open.
#[cfg(not(feature = "v4l"))]
type Device = std::convert::Infallible;

#[cfg(not(feature = "v4l"))]
fn open_device(s: &CameraSettings) -> Result<Device> {
    anyhow::bail!(
        "this build has no V4L2 support, so {} cannot be opened: rebuild with \
         `cargo build -p capture --features v4l` (needs libclang-dev)",
        s.device.display()
    )
}

#[cfg(not(feature = "v4l"))]
fn stream(o: Opened) -> Result<()> {
    match o.device {}
}
