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
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("camera: {e:#}");
            ExitCode::FAILURE
        }
    }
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

fn run(cli: Cli) -> Result<()> {
    let cfg = match &cli.config {
        Some(p) => SystemConfig::load(p)?,
        None => SystemConfig::embedded_default(),
    };
    let s = settings(&cli, &cfg)?;
    let duration = match cli.duration {
        Some(v) if v.is_finite() && v > 0.0 && v < 1e7 => {
            Some(std::time::Duration::from_secs_f64(v))
        }
        Some(v) => anyhow::bail!("--for must be a positive number of seconds, got {v}"),
        None => None,
    };
    let prefix = cli.prefix.clone().unwrap_or_else(|| cfg.prefix());
    capture_frames(&s, &cfg, &prefix, cli.frames, duration)
}

#[cfg(feature = "v4l")]
fn capture_frames(
    s: &CameraSettings,
    cfg: &SystemConfig,
    prefix: &Prefix,
    frames: Option<u64>,
    duration: Option<std::time::Duration>,
) -> Result<()> {
    use capture::camera::device;
    let cam = device::open(s)?;
    eprintln!(
        "camera: {} {} {}x{} at {:.1} fps -> process set `{prefix}`",
        s.device.display(),
        s.format.name(),
        s.width,
        s.height,
        cam.fps
    );
    let bus = shm_config::Bus::new(prefix, &cfg.services, "camera")?;
    let stats = device::run(&cam, s, &bus, frames, duration, |st| {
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

#[cfg(not(feature = "v4l"))]
fn capture_frames(
    s: &CameraSettings,
    _cfg: &SystemConfig,
    _prefix: &Prefix,
    _frames: Option<u64>,
    _duration: Option<std::time::Duration>,
) -> Result<()> {
    anyhow::bail!(
        "this build has no V4L2 support, so {} cannot be opened: rebuild with \
         `cargo build -p capture --features v4l` (needs libclang-dev)",
        s.device.display()
    )
}
