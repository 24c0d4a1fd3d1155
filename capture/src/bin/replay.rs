//! `replay`: publishes a recording (PNG directory or MCAP file) on the ground
//! station's frame service.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use capture::replay::{Recorded, Replay, ReplayInput, ReplayOptions};
use clap::Parser;
use shm_config::{Bus, Prefix, SourceConfig, SystemConfig};

/// Replay recorded frames over shared memory, zero-copy, at the recorded rate, a
/// fixed rate, or as fast as the estimator takes them; truth poses go out on the
/// reference service. A recording is a directory (DIR/frames/*.png + optional
/// DIR/truth.csv, as `synth record --out` writes) or an MCAP file
/// (foxglove.RawImage frames + /reference truth, as `record` and
/// `synth record --mcap` write; or foxglove.CompressedImage JPEG/PNG frames, as a
/// driver passing MJPG through records them, decoded as the camera process would).
#[derive(Parser)]
#[command(
    name = "replay",
    version,
    after_help = "Examples:\n  \
        replay --dir ../shared/samples/flight --prefix gs\n  \
        replay --mcap run.mcap --loop\n  \
        replay --config config/groundstation.toml   # [source] kind = \"replay\" or \"mcap\""
)]
struct Args {
    /// System config; its [source] (kind = "replay" or "mcap") and [services] are used.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Recording directory (overrides the config's source).
    #[arg(long, conflicts_with = "mcap")]
    dir: Option<PathBuf>,
    /// MCAP recording (overrides the config's source).
    #[arg(long)]
    mcap: Option<PathBuf>,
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
    /// Do not publish the truth (truth.csv, the MCAP /reference) on the reference service.
    #[arg(long)]
    no_truth: bool,
    /// Stop after this many frames.
    #[arg(long)]
    max_frames: Option<u64>,
    /// Wait for an estimator to be up before the first frame (up to --wait-timeout-s).
    #[arg(long)]
    wait_for_estimator: bool,
    /// Seconds --wait-for-estimator waits at most; then it starts anyway.
    #[arg(long, default_value_t = 10.0)]
    wait_timeout_s: f64,
}

fn main() -> ExitCode {
    let replay = match setup(Args::parse()) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("replay: {e:#}");
            return ExitCode::from(shm_config::EXIT_SETUP);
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

/// Options, bus and the loaded recording.
type Setup = (ReplayOptions, Bus, Recorded);

fn setup(args: Args) -> anyhow::Result<Setup> {
    let cfg = match &args.config {
        Some(path) => SystemConfig::load(path)?,
        None => SystemConfig::embedded_default(),
    };
    let from_flags = match (args.dir, args.mcap) {
        (Some(d), _) => Some(ReplayInput::Dir(d)),
        (None, Some(f)) => Some(ReplayInput::Mcap(f)),
        (None, None) => None,
    };
    let mut opts = match (&cfg.source, &args.config) {
        (
            SourceConfig::Replay {
                dir: path,
                fps,
                looping,
                as_fast_as_possible,
                publish_truth,
            }
            | SourceConfig::Mcap {
                file: path,
                fps,
                looping,
                as_fast_as_possible,
                publish_truth,
            },
            Some(_),
        ) => {
            let input = match &cfg.source {
                SourceConfig::Mcap { .. } => ReplayInput::Mcap(path.clone()),
                _ => ReplayInput::Dir(path.clone()),
            };
            let mut o = ReplayOptions::of(from_flags.clone().unwrap_or(input));
            o.fps = *fps;
            o.looping = *looping;
            o.as_fast_as_possible = *as_fast_as_possible;
            o.publish_truth = *publish_truth;
            o
        }
        _ => match from_flags {
            Some(input) => ReplayOptions::of(input),
            None => match &args.config {
                Some(path) => anyhow::bail!(
                    "{}: source.kind is not \"replay\" or \"mcap\"; pass --dir or --mcap",
                    path.display()
                ),
                None => anyhow::bail!("no recording: pass --dir DIR, --mcap FILE or --config FILE"),
            },
        },
    };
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
    // Fail here, as a setup error, on an unreadable recording.
    let rec = Recorded::load(&opts.input)?;
    eprintln!(
        "replay: {}: {} frames{}{}{}",
        opts.input,
        rec.len(),
        if rec.has_truth() { " with truth" } else { "" },
        match rec.skipped() {
            0 => String::new(),
            n => format!(", {n} malformed messages skipped"),
        },
        match rec.damaged_chunks() {
            0 => String::new(),
            n => format!(", {n} damaged chunks skipped"),
        }
    );
    let bus = Bus::new(&prefix, &cfg.services, "replay").context("opening the bus")?;
    shm_config::sched::apply(&cfg.realtime, "replay");
    Ok((opts, bus, rec))
}

fn run((opts, bus, rec): Setup) -> anyhow::Result<()> {
    let stats = Replay::with_recording(&opts, &bus, rec)?.run()?;
    let span_s = (stats.last_ns.saturating_sub(stats.first_ns)) as f64 * 1e-9;
    eprintln!(
        "replay: {} frames ({} corrupt, {} skipped, {} damaged chunks, {} late, {} without pose) in {:.3} s{}",
        stats.published,
        stats.corrupt,
        stats.skipped,
        stats.damaged_chunks,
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
