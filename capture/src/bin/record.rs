//! `record`: frames, poses, references and controller commands of a running process
//! set into an MCAP file that Foxglove opens (images foxglove.RawImage, poses
//! foxglove.PoseInFrame, commands JSON on /command).

use anyhow::Result;
use capture::record::{record_live, Compression};
use clap::Parser;
use shm_config::config::SystemConfig;
use shm_config::names::Prefix;
use shm_config::Bus;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "record",
    version,
    about = "Record the frame, pose, reference and command services into an MCAP file (Foxglove).",
    after_help = "Examples:\n  record --out run.mcap --for 30\n  record --out run.mcap --prefix gs2 --compression zstd"
)]
struct Cli {
    /// MCAP file to write (overwritten).
    #[arg(long)]
    out: PathBuf,
    /// System config of the process set (QoS, prefix); default: built-in.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
    /// Stop after this many seconds (else at Ctrl-C / SIGTERM).
    #[arg(long = "for", value_name = "SECONDS")]
    duration: Option<f64>,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = Compression::Lz4)]
    compression: Compression,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("record: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let duration = match cli.duration {
        Some(s) if s.is_finite() && s > 0.0 && s < 1e7 => Some(Duration::from_secs_f64(s)),
        Some(s) => anyhow::bail!("--for must be a positive number of seconds, got {s}"),
        None => None,
    };
    let cfg = match &cli.config {
        Some(p) => SystemConfig::load(p)?,
        None => SystemConfig::embedded_default(),
    };
    let prefix = cli.prefix.unwrap_or_else(|| cfg.prefix());
    let bus = Bus::new(&prefix, &cfg.services, "record")?;
    eprintln!("record: {} <- process set `{prefix}`", cli.out.display());
    let (stats, missed) = record_live(&bus, &cli.out, cli.compression, duration)?;
    println!(
        "record: wrote {}: {} frames ({} skipped as corrupt), {} poses ({} valid), {} references, {} commands",
        cli.out.display(),
        stats.frames,
        stats.frames_skipped,
        stats.poses,
        stats.valid_poses,
        stats.references,
        stats.commands
    );
    if missed.frames > 0 || missed.poses > 0 {
        println!(
            "record: missed {} frames and {} poses (the recorder fell behind; the pipeline did not wait)",
            missed.frames, missed.poses
        );
    }
    Ok(())
}
