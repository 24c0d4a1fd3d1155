//! `camera`: a V4L2 camera as the frame source of a process set (YUYV or MJPG from the
//! device, RGB8 frames on the frame service). Needs the `v4l` cargo feature.

use anyhow::Result;
use capture::camera::controls::ControlSetting;
use capture::camera::{CameraSettings, SettingsFlags};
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
        Examples:\n  camera --list --device /dev/video0\n  \
        camera --device /dev/video0 --width 640 --height 480 --fps 30 --format yuyv\n  \
        camera --exposure-us 2000 --gain 16 --control power_line_frequency=1\n  \
        camera --config groundstation.toml --frames 300"
)]
struct Cli {
    /// System config (its [source] kind = "v4l" gives device, size, fps, format).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
    #[command(flatten)]
    camera: SettingsFlags,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long = "for", value_name = "SECONDS")]
    duration: Option<f64>,
    /// Print the device's formats, sizes, rates and controls, and exit.
    #[arg(long)]
    list: bool,
    /// A fixed exposure, microseconds (auto-exposure off): short, so the fringes do
    /// not smear while the vehicle moves.
    #[arg(long)]
    exposure_us: Option<f64>,
    /// A fixed gain, in the device's units (see --list).
    #[arg(long)]
    gain: Option<i64>,
    /// Any control, NAME=VALUE as --list names it; repeatable.
    #[arg(long = "control", value_name = "NAME=VALUE")]
    controls: Vec<ControlSetting>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if cli.list {
        let path = cli
            .camera
            .device
            .clone()
            .unwrap_or_else(|| "/dev/video0".into());
        return match capture::camera::list_device(&path) {
            Ok(text) => {
                print!("{text}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("camera: {e}");
                ExitCode::from(shm_config::EXIT_SETUP)
            }
        };
    }
    let opened = match setup(cli) {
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

fn setup(cli: Cli) -> Result<Opened> {
    let cfg = match &cli.config {
        Some(p) => SystemConfig::load(p)?,
        None => SystemConfig::embedded_default(),
    };
    let settings = CameraSettings::from_source_and_flags(&cfg.source, &cli.camera)
        .map_err(anyhow::Error::msg)?;
    let duration = match cli.duration {
        Some(v) if v.is_finite() && v > 0.0 && v < 1e7 => {
            Some(std::time::Duration::from_secs_f64(v))
        }
        Some(v) => anyhow::bail!("--for must be a positive number of seconds, got {v}"),
        None => None,
    };
    let prefix = cli.prefix.clone().unwrap_or_else(|| cfg.prefix());
    let device = open_device(&settings, &cli)?;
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

/// Opens the camera and sets the controls asked for, printing what the device took.
#[cfg(feature = "v4l")]
fn open_device(s: &CameraSettings, cli: &Cli) -> Result<Device> {
    let (cam, set) = capture::camera::device_controls::open_with_controls(
        s,
        cli.exposure_us,
        cli.gain,
        &cli.controls,
    )?;
    for (name, now) in set {
        eprintln!(
            "camera: {name} = {}",
            now.map_or("?".into(), |v| v.to_string())
        );
    }
    Ok(cam)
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
fn open_device(s: &CameraSettings, _: &Cli) -> Result<Device> {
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
