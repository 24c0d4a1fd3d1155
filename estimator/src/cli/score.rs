//! `estimator score`: pose files against truth, the error table of the thesis.

use anyhow::Context;
use estimator::records::{read_poses, read_truth};
use estimator::score::{report, score};
use std::path::PathBuf;

/// Arguments of `estimator score`.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  estimator score --truth samples/flight/truth.csv \\\n      --poses lights.csv --poses moire.csv\n\n\
Errors are max / RMS per true-altitude band (28-51, 51-66, 66-90 cm) and overall, split by\n\
attitude (within / beyond 5 degrees) when both occur. An integer slip is a good frame whose\n\
X or Y error exceeds half the fine moire period h k L / d of the target. Good frames with\n\
the whole target in view (lights 2 px inside the image, strip corners 2 px) are counted\n\
apart: a view past the target's edge has no strip to measure."
)]
pub struct Args {
    /// Truth CSV (frame,t_ns,kind,x,y,z,qw,qx,qy,qz,roll,pitch,yaw).
    #[arg(long)]
    truth: PathBuf,
    /// Pose CSV to score; repeat to compare files side by side (labelled by file name).
    #[arg(long = "poses", required = true)]
    poses: Vec<PathBuf>,
    /// Target file (for the fine fringe period of the slip count); default: the built-in target.
    #[arg(long)]
    target: Option<PathBuf>,
    /// Camera the frames were taken with (for the count of frames with the whole target
    /// in view); default: the built-in eye camera.
    #[arg(long)]
    camera: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let target = super::load_target(args.target.as_deref())?;
    let camera = super::load_camera(args.camera.as_deref())?;
    let truth = read_truth(&args.truth)?;
    anyhow::ensure!(!truth.is_empty(), "{}: no truth rows", args.truth.display());
    let mut scores = Vec::new();
    for path in &args.poses {
        let rows = read_poses(path).with_context(|| format!("scoring {}", path.display()))?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        let mut label = stem.unwrap_or_else(|| path.display().to_string());
        if scores.iter().any(|(l, _)| *l == label) {
            label = path.display().to_string();
        }
        scores.push((label, score(&truth, &rows, &target, Some(&camera))));
    }
    print!("{}", report(&scores));
    Ok(())
}
