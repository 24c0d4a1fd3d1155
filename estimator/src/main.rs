//! `estimator`: the moire pose estimator's command line.
//!
//! Subcommands are thin shells around the library, one module each in `cli/`.

use clap::{Parser, Subcommand};

mod cli;

/// Camera pose from a moire landing target: offline runs, scoring, calibration,
/// and the real-time estimator process of the ground station.
#[derive(Parser)]
#[command(name = "estimator", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Estimate the pose of every frame of a recorded set and write the pose CSV.
    Offline(cli::offline::Args),
    /// Compare pose CSVs against truth and print the error table (thesis Table 4.2).
    Score(cli::score::Args),
    /// Fit each strip's k and phase offset from frames with reference poses.
    Calibrate(cli::calibrate::Args),
    /// The real-time process: frames in, poses out, over shared memory.
    Run(cli::run::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Offline(a) => cli::offline::run(a),
        Command::Score(a) => cli::score::run(a),
        Command::Calibrate(a) => cli::calibrate::run(a),
        Command::Run(a) => cli::run::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("estimator: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
