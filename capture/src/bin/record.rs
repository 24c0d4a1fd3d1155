//! `record`: frames, poses, references and controller commands of a running process
//! set into an MCAP file that Foxglove opens (images foxglove.RawImage, poses
//! foxglove.PoseInFrame, commands JSON on /command); `record --recover IN OUT` turns
//! a recording whose recorder was killed into a file standard readers open.

use anyhow::Result;
use capture::record::{record_live, Compression};
use capture::record_recover::recover;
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
    after_help = "Examples:\n  record --out run.mcap --for 30\n  record --out run.mcap --prefix gs2 --compression zstd\n  \
                  record --recover killed.mcap fixed.mcap\n\n\
                  A recording whose recorder was killed (SIGKILL, a crash) has no footer, and\n\
                  standard readers reject it. The recorder closes and flushes a chunk every\n\
                  1 MiB or 1 s, so only the open chunk is lost: --recover copies everything\n\
                  else into a valid MCAP file OUT (never IN) and prints what it kept and lost."
)]
struct Cli {
    /// MCAP file to write (overwritten).
    #[arg(long, required_unless_present = "recover")]
    out: Option<PathBuf>,
    /// Repair a recording whose recorder was killed (or a cut or damaged MCAP file):
    /// copy every intact schema, channel and message of IN into a new, valid MCAP
    /// file OUT (not IN), and print what was kept and lost.
    #[arg(
        long,
        num_args = 2,
        value_names = ["IN", "OUT"],
        conflicts_with_all = ["out", "config", "prefix", "duration"]
    )]
    recover: Option<Vec<PathBuf>>,
    /// System config of the process set (QoS, prefix); default: built-in.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    prefix: Option<Prefix>,
    /// Stop after this many seconds (else at Ctrl-C / SIGTERM).
    #[arg(long = "for", value_name = "SECONDS")]
    duration: Option<f64>,
    /// Chunk compression (of OUT too, with --recover).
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
    if let Some([input, out]) = cli.recover.as_deref() {
        let report = recover(input, out, cli.compression)?;
        println!(
            "record: recovered {} -> {}\n{report}",
            input.display(),
            out.display()
        );
        return Ok(());
    }
    let Some(out) = cli.out else {
        anyhow::bail!("--out FILE.mcap is needed (or --recover IN OUT)");
    };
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
    eprintln!("record: {} <- process set `{prefix}`", out.display());
    let (stats, missed) = record_live(&bus, &out, cli.compression, duration)?;
    println!(
        "record: wrote {}: {} frames ({} skipped as corrupt), {} poses ({} valid), {} references, {} commands",
        out.display(),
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
