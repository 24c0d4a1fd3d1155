//! `groundstation`: the launcher. One command starts the process set of the ground
//! station from the system config (frame source, estimator, latency monitor),
//! supervises it (restarts with backoff, cleans the shared memory of dead
//! processes), and stops it cleanly on Ctrl-C or SIGTERM.

mod binaries;
mod collector;
mod demo;
mod launch;
mod summary;
mod supervisor;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use shm_config::{Prefix, SourceConfig, SystemConfig};

/// Ground station for landing on a moire target: starts and supervises the process
/// set (frame source, estimator, monitor) over iceoryx2 shared memory.
#[derive(Parser)]
#[command(name = "groundstation", version, about)]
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
    /// Render the demo flight, run the whole set on it, print accuracy and latency.
    Demo {
        /// Replay this recording (DIR/frames/*.png + DIR/truth.csv) instead.
        #[arg(long)]
        frames: Option<PathBuf>,
        /// Frames to render for the built-in flight.
        #[arg(long, default_value_t = 200)]
        count: u64,
        /// Fixed replay rate (default: the recorded 20 Hz).
        #[arg(long)]
        fps: Option<f64>,
        /// Decode ahead, publish each frame as soon as the previous pose came back.
        #[arg(long)]
        as_fast_as_possible: bool,
        /// Estimation method: thesis, lights or moire.
        #[arg(long)]
        method: Option<String>,
        #[arg(long)]
        prefix: Option<Prefix>,
        #[arg(long)]
        no_monitor: bool,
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
            launch_and_report(&cfg, summary, stop_after)
        }
        Cmd::Demo {
            frames,
            count,
            fps,
            as_fast_as_possible,
            method,
            prefix,
            no_monitor,
        } => {
            let dir = demo::frames(frames, count)?;
            let mut cfg = demo::config(&dir, fps, as_fast_as_possible);
            if let Some(p) = prefix {
                cfg.prefix = p.to_string();
            }
            if let Some(m) = method {
                cfg.estimator.method = m;
            }
            cfg.monitor.enabled &= !no_monitor;
            // Re-validate what the flags changed.
            let cfg = SystemConfig::from_toml_str(&cfg.to_toml_string(), "demo config")?;
            if let SourceConfig::Replay { dir, .. } = &cfg.source {
                eprintln!("groundstation: demo on {}", dir.display());
            }
            launch_and_report(&cfg, true, None)
        }
        Cmd::Clean { prefix } => {
            let cleaned = shm_config::bus::cleanup_dead_nodes(&prefix)?;
            if cleaned.alive > 0 {
                anyhow::bail!(
                    "{} nodes of `{prefix}` are alive; stop them first",
                    cleaned.alive
                );
            }
            let n = shm_config::bus::remove_leftover_files(&prefix);
            eprintln!(
                "groundstation: removed {} dead nodes and {n} files of `{prefix}`",
                cleaned.dead_removed
            );
            Ok(())
        }
    }
}

fn launch_and_report(
    cfg: &SystemConfig,
    summary: bool,
    stop_after: Option<Duration>,
) -> anyhow::Result<()> {
    let opts = launch::LaunchOptions {
        monitor: false,
        linger: Duration::from_millis(500),
        stop_after,
    };
    let outcome = launch::run(cfg, &opts)?;
    if summary {
        println!(
            "{}",
            summary::render(&outcome.collector.poses, &outcome.collector.references)
        );
    }
    if outcome.restarts > 0 {
        println!("restarts: {}", outcome.restarts);
    }
    let interrupted = outcome.interrupted;
    drop(outcome);
    let left = launch::clean(cfg)?;
    if left > 0 {
        eprintln!("groundstation: removed {left} leftover shared-memory files");
    }
    if interrupted {
        eprintln!("groundstation: stopped");
    }
    Ok(())
}
