//! `perf`: latency tools of the ground station (monitor, report, hop).

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use perf::display::render;
use perf::hop::{measure, receivers_realtime, IceoryxHop, SocketHop, FRAME_SIZES};
use perf::monitor::{run, MonitorOptions};
use shm_config::config::SystemConfig;
use shm_config::names::Prefix;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "perf",
    version,
    about = "Latency of the ground station's process set"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Attach to a running process set and show per-stage latency, rates, drops and
    /// accuracy every period (Ctrl-C or --for ends it with a summary).
    Monitor {
        /// System config of the process set (QoS, prefix, budgets); default: built-in.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Process-set prefix (overrides the config's).
        #[arg(long)]
        prefix: Option<Prefix>,
        /// Write an HdrHistogram interval log (one tagged histogram per stage per period).
        #[arg(long)]
        log: Option<PathBuf>,
        /// Stop after this many seconds and print the summary.
        #[arg(long = "for", value_name = "SECONDS", value_parser = positive_seconds)]
        duration: Option<f64>,
        /// Seconds per reporting interval (default: the config's monitor.report_period_s).
        #[arg(long, value_parser = positive_seconds)]
        period: Option<f64>,
        /// Largest pose/reference time difference still paired, ms (0: exact frame time).
        #[arg(long, default_value_t = 1.0)]
        reference_tolerance_ms: f64,
        /// Print only the final summary.
        #[arg(long)]
        quiet: bool,
    },
    /// Draw the percentile plots (PNG + SVG) and .hgrm tables of an interval log.
    Report {
        /// Interval log written by `perf monitor --log`.
        log: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
    },
    /// Quick IPC hop measurement, iceoryx2 vs unix socket, at 640x480, 1080p and 4K RGB.
    ///
    /// By default hops go back to back: the transport's own cost. With `--gap-us`
    /// the sender pauses that long before each hop, so the receiver has gone to
    /// sleep and the figure includes how fast this machine wakes an idle CPU (at 20
    /// frames/s the estimator sleeps 50 ms between frames).
    Hop {
        /// Timed hops per transport and size.
        #[arg(long, default_value_t = 2000)]
        count: usize,
        /// Pause before each hop, microseconds.
        #[arg(long, default_value_t = 0)]
        gap_us: u64,
    },
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v < 1e7 => Ok(v),
        _ => Err(format!("`{s}` is not a positive number of seconds")),
    }
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("perf: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn real_main() -> Result<()> {
    match Cli::parse().command {
        Command::Monitor {
            config,
            prefix,
            log,
            duration,
            period,
            reference_tolerance_ms,
            quiet,
        } => {
            let cfg = match &config {
                Some(p) => SystemConfig::load(p)?,
                None => SystemConfig::embedded_default(),
            };
            if !(reference_tolerance_ms.is_finite() && reference_tolerance_ms >= 0.0) {
                anyhow::bail!("--reference-tolerance-ms must be >= 0");
            }
            let opts = MonitorOptions {
                prefix: prefix.unwrap_or_else(|| cfg.prefix()),
                limits: cfg.services.clone(),
                budget_ns: cfg.budgets.capture_to_pose_ns,
                period: Duration::from_secs_f64(period.unwrap_or(cfg.monitor.report_period_s)),
                log,
                duration: duration.map(Duration::from_secs_f64),
                reference_tolerance_ns: (reference_tolerance_ms * 1e6) as u64,
                live: !quiet,
            };
            let total = run(&opts)?;
            println!(
                "{}",
                render(
                    &format!("perf monitor [{}] run summary", opts.prefix),
                    &total
                )
            );
            Ok(())
        }
        Command::Report { log, out } => {
            let r = perf::report::run(&log, &out)?;
            print!("{}", r.summary);
            for f in &r.files {
                println!("wrote {}", f.display());
            }
            Ok(())
        }
        Command::Hop { count, gap_us } => {
            let gap = std::time::Duration::from_micros(gap_us);
            println!(
                "receivers: {}; pause before each hop: {gap:?}",
                if receivers_realtime() {
                    "SCHED_FIFO"
                } else {
                    "normal scheduling (SCHED_FIFO refused)"
                }
            );
            println!(
                "{:<12} {:>12} {:>12} {:>12} {:>12}",
                "frame", "transport", "median", "p99", "max"
            );
            for (label, size) in FRAME_SIZES {
                let mut ice = IceoryxHop::new(&format!("cli{size}"), size)
                    .with_context(|| format!("setting up the iceoryx2 hop for {label}"))?;
                let mut sock = SocketHop::new(size)?;
                for (name, h) in [
                    ("iceoryx2", measure(&mut ice, count / 10 + 1, count, gap)?),
                    ("uds-copy", measure(&mut sock, count / 10 + 1, count, gap)?),
                ] {
                    let us = |v: u64| format!("{:.1} us", v as f64 / 1e3);
                    println!(
                        "{label:<12} {name:>12} {:>12} {:>12} {:>12}",
                        us(h.value_at_quantile(0.5)),
                        us(h.value_at_quantile(0.99)),
                        us(h.max())
                    );
                }
            }
            Ok(())
        }
    }
}
