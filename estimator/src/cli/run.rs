//! `estimator run`: the real-time estimator process of the ground station.
//!
//! Frames arrive on the frame service (zero-copy); the process sleeps in a WaitSet
//! on the frame event, takes the NEWEST frame when it wakes (older queued frames are
//! counted as dropped, never worked through), runs the library on the shared-memory
//! pixels in place, and publishes one `PoseMsg` per processed frame with every stage
//! stamp. Shared memory lives only here in `cli/`: the library stays pure.

mod message;
mod process;
mod references;

use std::path::PathBuf;

use estimator::{Camera, Method, Target};
use shm_config::{Prefix, SystemConfig};

/// Arguments of `estimator run`.
#[derive(clap::Args)]
pub struct Args {
    /// System config (TOML); default: the embedded one.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
    /// Method (overrides the config's estimator.method): thesis, lights or moire.
    #[arg(long)]
    method: Option<Method>,
    /// Exit after this many poses (tests, benchmarks).
    #[arg(long)]
    max_poses: Option<u64>,
}

/// Exit code of a setup error (bad config or calibration): the launcher does not
/// restart a process that exits with it, since restarting cannot help.
const EXIT_SETUP: i32 = 2;

pub fn run(args: Args) -> anyhow::Result<()> {
    let (prefix, limits, camera, target, settings) = match setup(args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("estimator: {e:#}");
            std::process::exit(EXIT_SETUP);
        }
    };
    let stats = process::run(&prefix, &limits, camera, target, &settings)?;
    eprintln!(
        "estimator: {} poses ({} valid), {} frames dropped ({} skipped for a newer one), {} bad frames",
        stats.poses, stats.valid, stats.dropped, stats.skipped, stats.bad_frames
    );
    Ok(())
}

type Setup = (
    Prefix,
    shm_config::ServiceLimits,
    Camera,
    Target,
    process::Settings,
);

fn setup(args: Args) -> anyhow::Result<Setup> {
    let cfg = match &args.config {
        Some(path) => SystemConfig::load(path)?,
        None => SystemConfig::embedded_default(),
    };
    let method = match args.method {
        Some(m) => m,
        None => cfg
            .estimator
            .method
            .parse::<Method>()
            .map_err(|e| anyhow::anyhow!("estimator.method: {e}"))?,
    };
    let camera = super::load_camera(cfg.calibration.camera.as_deref())?;
    let target = super::load_target(cfg.calibration.target.as_deref())?;
    let prefix = args.prefix.unwrap_or_else(|| cfg.prefix());
    let settings = process::Settings {
        method,
        readout_s: cfg.calibration.readout_ms * 1e-3,
        use_reference: cfg.estimator.use_reference,
        reference_max_age_ns: cfg.estimator.reference_max_age_ns,
        max_poses: args.max_poses,
    };
    shm_config::sched::apply(&cfg.realtime, "estimator");
    Ok((prefix, cfg.services, camera, target, settings))
}
