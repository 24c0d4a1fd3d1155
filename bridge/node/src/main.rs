//! `bridge`: motion capture (Vicon, OptiTrack) and GPS into the process set.
//!
//! `bridge run` listens where `[bridge]` says, takes datagrams only from its
//! allow-lists, and publishes the camera pose in the target frame T on the reference
//! service and the carrier's pose and velocity on the carrier service. `bridge log`
//! writes the references of a running set as truth.csv.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Parser, Subcommand};
use shm_config::{node, Prefix};

#[derive(Parser)]
#[command(
    about = "Reference bridge: Vicon, OptiTrack and GPS poses into the process set, in the target frame",
    after_help = "Examples:\n  bridge run --config config/flight-moving.toml        # as the launcher runs it\n  bridge log --prefix gs --out /tmp/flight --for 30     # references -> /tmp/flight/truth.csv\n  estimator offline --frames /tmp/flight --reference /tmp/flight/truth.csv --out p.csv"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct Common {
    /// System config (TOML); default: the embedded one.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
}

#[derive(Subcommand)]
enum Command {
    /// Listen and publish until SIGINT/SIGTERM.
    Run(Common),
    /// Write the set's references as DIR/truth.csv (kind `good`).
    Log {
        #[command(flatten)]
        common: Common,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Stop after this many seconds.
        #[arg(long = "for")]
        duration: Option<f64>,
        /// Stop after this many rows.
        #[arg(long)]
        count: Option<u64>,
    },
}

/// A config error as one line: the TOML parser's message spans several (a snippet of
/// the file with a caret); its first line says where and its last what, naming the key.
fn one_line(e: impl std::fmt::Display) -> String {
    let text = e.to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    match lines.as_slice() {
        [] => String::new(),
        [one] => (*one).to_string(),
        [first, .., last] => format!("{first}: {last}"),
    }
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Run(c) => {
            let (cfg, prefix) = node::or_setup_exit(
                "bridge",
                node::load(c.config.as_deref(), c.prefix).map_err(one_line),
            );
            // A reference is as time-critical as a frame: same scheduling as the estimator.
            shm_config::sched::apply(&cfg.realtime, "bridge");
            let (counters, publisher) = bridge_node::service::run(&cfg, &prefix)?;
            eprintln!("{}", bridge_node::service::report(&counters, &publisher));
        }
        Command::Log {
            common,
            out,
            duration,
            count,
        } => {
            let (cfg, prefix) = node::or_setup_exit(
                "bridge log",
                node::load(common.config.as_deref(), common.prefix).map_err(one_line),
            );
            let d = duration
                .filter(|s| s.is_finite() && *s > 0.0)
                .map(Duration::from_secs_f64);
            let (rows, skipped) = bridge_node::log::run(&prefix, &cfg.services, &out, d, count)?;
            eprintln!(
                "bridge log: {rows} references written to {} ({skipped} without attitude or corrupt skipped)",
                out.join("truth.csv").display()
            );
        }
    }
    Ok(())
}
