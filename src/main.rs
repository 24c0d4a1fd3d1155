//! `groundstation`: the launcher. One command starts the process set of the ground
//! station from the system config (frame source, estimator, latency monitor),
//! supervises it (restarts with backoff, cleans the shared memory of dead
//! processes), and stops it cleanly on Ctrl-C or SIGTERM.

mod binaries;
mod claim;
mod collector;
mod demo;
mod launch;
mod output;
mod summary;
mod supervisor;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use shm_config::{Prefix, SystemConfig};

/// Ground station for landing on a moire target: starts and supervises the process
/// set (frame source, estimator, monitor) over iceoryx2 shared memory.
#[derive(Parser)]
#[command(
    name = "groundstation",
    version,
    after_help = "Frame sources ([source] kind in the config): synth (the synthetic camera, \
        live), replay (a PNG recording), mcap (an MCAP recording), v4l (a camera).\n\
        Examples:\n  \
        groundstation demo                                  # land on the moving carrier (simulated)\n  \
        groundstation demo --flight static --faults --latency-ms 100\n  \
        groundstation demo --record run.mcap                # and the frames, poses, commands for Foxglove\n  \
        groundstation demo --scenario descent               # the estimator alone, built-in descent\n  \
        groundstation demo --scenario capture/scenarios/hover.toml --count 100\n  \
        groundstation demo --frames ../shared/samples/flight\n  \
        groundstation demo --frames run.mcap --as-fast-as-possible\n  \
        groundstation run --config config/groundstation.toml --summary\n  \
        groundstation clean --prefix gs"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the process set of a system config until its source ends or Ctrl-C.
    Run {
        /// System config (see config/groundstation.toml).
        #[arg(long)]
        config: PathBuf,
        /// Process-set prefix (overrides the config's).
        #[arg(long)]
        prefix: Option<Prefix>,
        /// Run without the latency monitor.
        #[arg(long)]
        no_monitor: bool,
        /// Print the accuracy and latency summary at the end.
        #[arg(long)]
        summary: bool,
        /// Stop after this many seconds (as on Ctrl-C).
        #[arg(long = "for", value_name = "SECONDS")]
        run_for: Option<f64>,
    },
    /// Fly the simulated vehicle onto the moving carrier by the moire target alone
    /// (the whole loop: vehicle, camera, estimator, bridge, controller), then print the
    /// touchdown, accuracy and latency; or, with --scenario / --frames, run the
    /// estimator alone on a scenario or a recording.
    Demo {
        /// Which simulated flight (thesis chapter 5).
        #[arg(long, value_enum, default_value_t = demo::Flight::Moving)]
        flight: demo::Flight,
        /// Flight: faulted frames and blackouts (the built-in `faults` camera).
        #[arg(long)]
        faults: bool,
        /// Flight: hold every pose this long before the controller sees it (the
        /// thesis's 50-100 ms), ms.
        #[arg(long, value_name = "MS")]
        latency_ms: Option<f64>,
        /// Fly this scenario instead: a file (see capture/scenarios/) or a built-in
        /// name (descent, hover, wander, grid, faults).
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Replay this recording instead of the synthetic camera: DIR
        /// (DIR/frames/*.png + DIR/truth.csv) or FILE.mcap.
        #[arg(long, value_name = "PATH", conflicts_with = "scenario")]
        frames: Option<PathBuf>,
        /// Frames the synthetic camera renders (default: the scenario's).
        #[arg(long)]
        count: Option<u64>,
        /// Frame rate (default: the scenario's, or the recorded rate of --frames).
        #[arg(long)]
        fps: Option<f64>,
        /// With --frames: decode ahead, publish each frame as soon as the previous
        /// pose came back (measures throughput).
        #[arg(long, requires = "frames")]
        as_fast_as_possible: bool,
        /// Estimation method: thesis, lights or moire.
        #[arg(long)]
        method: Option<String>,
        /// Process-set prefix (default: gs).
        #[arg(long)]
        prefix: Option<Prefix>,
        /// Run without the latency monitor.
        #[arg(long)]
        no_monitor: bool,
        /// Also record the set into this MCAP file (frames, poses, references, commands).
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
    },
    /// Remove the shared-memory leftovers of a process set that was killed.
    Clean {
        #[arg(long, default_value = "gs")]
        prefix: Prefix,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("groundstation: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Cmd::Run {
            config,
            prefix,
            no_monitor,
            summary,
            run_for,
        } => {
            let mut cfg = SystemConfig::load(&config)?;
            if let Some(p) = prefix {
                cfg.prefix = p.to_string();
            }
            cfg.monitor.enabled &= !no_monitor;
            let stop_after = match run_for {
                Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
                Some(s) => anyhow::bail!("--for must be > 0 seconds, got {s}"),
                None => None,
            };
            launch::run_and_report(&cfg, summary, stop_after, None)
        }
        Cmd::Demo {
            flight,
            faults,
            latency_ms,
            scenario,
            frames,
            count,
            fps,
            as_fast_as_possible,
            method,
            prefix,
            no_monitor,
            record,
        } => {
            let camera_only = frames.is_some() || scenario.is_some();
            let mut cfg = if camera_only {
                demo::config(&demo::DemoSource {
                    frames,
                    scenario,
                    count,
                    fps,
                    as_fast_as_possible,
                })?
            } else {
                if count.is_some() || fps.is_some() {
                    anyhow::bail!("--count and --fps go with --scenario or --frames");
                }
                demo::flight_config(flight, faults, latency_ms)?
            };
            if let Some(p) = prefix {
                cfg.prefix = p.to_string();
            }
            if let Some(m) = method {
                cfg.estimator.method = m;
            }
            cfg.monitor.enabled &= !no_monitor;
            // Re-validate what the flags changed.
            let cfg = SystemConfig::from_toml_str(&cfg.to_toml_string(), "demo config")?;
            let what = if camera_only {
                format!("on the {}", launch::describe_source(&cfg.source))
            } else {
                let parts = "simulated x500, synthetic camera, moire estimator, Vicon bridge";
                format!("flight: {} ({parts}, controller)", flight.name())
            };
            eprintln!("groundstation: demo {what}");
            launch::run_and_report(&cfg, true, None, record)
        }
        Cmd::Clean { prefix } => launch::clean_killed(&prefix),
    }
}
