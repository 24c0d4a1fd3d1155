//! `replay`: publishes a recorded frame set on the ground station's frame service.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use capture::replay::{Recording, Replay, ReplayOptions};
use clap::Parser;
use shm_config::{Bus, Prefix, SourceConfig, SystemConfig};

/// Replay recorded frames (DIR/frames/*.png + optional DIR/truth.csv) over shared
/// memory, zero-copy, at the recorded rate, a fixed rate, or as fast as the
/// estimator takes them; truth poses go out on the reference service.
#[derive(Parser)]
#[command(name = "replay", version, about)]
struct Args {
    /// System config; its [source] (kind = "replay") and [services] are used.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Recording directory (overrides the config's source.dir).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
    /// Fixed rate in frames a second (default: the recorded rate).
    #[arg(long)]
    fps: Option<f64>,
    /// Start again at the first frame after the last.
    #[arg(long = "loop")]
    looping: bool,
    /// Decode all frames first, then publish each as soon as the previous one's pose arrived.
    #[arg(long)]
    as_fast_as_possible: bool,
    /// Do not publish truth.csv poses on the reference service.
    #[arg(long)]
    no_truth: bool,
    /// Stop after this many frames.
    #[arg(long)]
    max_frames: Option<u64>,
    /// Wait for an estimator to be up before the first frame (up to --wait-timeout-s).
    #[arg(long)]
    wait_for_estimator: bool,
    #[arg(long, default_value_t = 10.0)]
    wait_timeout_s: f64,
}

/// Exit code of a setup error (bad config, missing recording): restarting cannot help,
/// so the launcher does not.
const EXIT_SETUP: u8 = 2;

fn main() -> ExitCode {
    let replay = match setup(Args::parse()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("replay: {e:#}");
            return ExitCode::from(EXIT_SETUP);
        }
    };
    match run(replay) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("replay: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn setup(args: Args) -> anyhow::Result<(ReplayOptions, Bus)> {
    let cfg = match &args.config {
        Some(path) => SystemConfig::load(path)?,
        None => SystemConfig::embedded_default(),
    };
    let mut opts = match (&cfg.source, &args.config) {
        (
            SourceConfig::Replay {
                dir,
                fps,
                looping,
                as_fast_as_possible,
                publish_truth,
            },
            Some(_),
        ) => {
            let mut o = ReplayOptions::new(dir.clone());
            o.fps = *fps;
            o.looping = *looping;
            o.as_fast_as_possible = *as_fast_as_possible;
            o.publish_truth = *publish_truth;
            o
        }
        (other, Some(path)) if args.dir.is_none() => anyhow::bail!(
            "{}: source.kind is not \"replay\" ({other:?}); pass --dir",
            path.display()
        ),
        _ => ReplayOptions::new(PathBuf::new()),
    };
    if let Some(dir) = args.dir {
        opts.dir = dir;
    }
    if opts.dir.as_os_str().is_empty() {
        anyhow::bail!("no recording: pass --dir DIR or --config FILE");
    }
    if let Some(f) = args.fps {
        if !(f.is_finite() && f > 0.0) {
            anyhow::bail!("--fps must be > 0, got {f}");
        }
        opts.fps = Some(f);
    }
    opts.looping |= args.looping;
    opts.as_fast_as_possible |= args.as_fast_as_possible;
    opts.publish_truth &= !args.no_truth;
    opts.max_frames = args.max_frames;
    opts.wait_for_estimator = args.wait_for_estimator;
    opts.wait_timeout = Duration::from_secs_f64(args.wait_timeout_s.clamp(0.0, 3600.0));
    let prefix = args.prefix.unwrap_or_else(|| cfg.prefix());
    let bus = Bus::new(&prefix, &cfg.services, "replay").context("opening the bus")?;
    // Fail here, as a setup error, on an unreadable recording.
    Recording::load(&opts.dir)?;
    shm_config::sched::apply(&cfg.realtime, "replay");
    Ok((opts, bus))
}

fn run((opts, bus): (ReplayOptions, Bus)) -> anyhow::Result<()> {
    let stats = Replay::open(&opts, &bus)?.run()?;
    let span_s = (stats.last_ns.saturating_sub(stats.first_ns)) as f64 * 1e-9;
    eprintln!(
        "replay: {} frames ({} corrupt, {} late, {} without pose) in {:.3} s{}",
        stats.published,
        stats.corrupt,
        stats.late,
        stats.pose_timeouts,
        span_s,
        if stats.interrupted {
            ", interrupted"
        } else {
            ""
        }
    );
    if span_s > 0.0 && stats.published > 1 {
        eprintln!(
            "replay: {:.1} frames/s",
            (stats.published - 1) as f64 / span_s
        );
    }
    Ok(())
}
