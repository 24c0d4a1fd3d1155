//! `estimator calibrate`: fit each strip's k and phase offset from frames with reference
//! poses (thesis section 3.3) and write the calibrated target file.

use anyhow::{bail, Context};
use estimator::calibrate::Calibrator;
use estimator::records::{list_frames, read_png, read_truth, FrameKind};

use std::collections::HashMap;
use std::path::PathBuf;

/// Arguments of `estimator calibrate`.
#[derive(clap::Args)]
pub struct Args {
    /// Recorded set: DIR/frames/*.png (or DIR/*.png), numbered like the reference rows.
    #[arg(long, value_name = "DIR")]
    pub frames: PathBuf,
    /// Reference poses of those frames (truth.csv format:
    /// frame,t_ns,kind,x,y,z,qw,qx,qy,qz,...); only `good` rows are used.
    #[arg(long, value_name = "CSV")]
    pub reference: PathBuf,
    /// Where to write the calibrated target file (TOML).
    #[arg(long, value_name = "TOML")]
    pub out: PathBuf,
    /// Camera file (ROS or OpenCV YAML); the shipped eye camera when absent.
    #[arg(long, value_name = "YAML")]
    pub camera: Option<PathBuf>,
    /// Target file to start from; the shipped thesis target when absent.
    #[arg(long, value_name = "TOML")]
    pub target: Option<PathBuf>,
    /// Fit the phase offsets only, keeping each strip's k.
    #[arg(long)]
    pub psi_only: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let camera = super::load_camera(args.camera.as_deref())?;
    let target = super::load_target(args.target.as_deref())?;
    let truth = read_truth(&args.reference)
        .with_context(|| format!("reading reference poses {}", args.reference.display()))?;
    let poses: HashMap<u64, _> = truth
        .iter()
        .filter(|r| r.kind == FrameKind::Good)
        .map(|r| (r.frame, r.pose))
        .collect();
    let frames = list_frames(&args.frames)?;
    let mut calibrator = Calibrator::new(camera, target);
    calibrator.fit_k = !args.psi_only;
    let bar = indicatif::ProgressBar::new(frames.len() as u64);
    let (mut used, mut skipped) = (0usize, 0usize);
    for (n, path) in &frames {
        bar.inc(1);
        let Some(pose) = poses.get(n) else {
            skipped += 1;
            continue;
        };
        let frame = match read_png(path) {
            Ok(f) => f,
            Err(e) => {
                bar.println(format!("skipping {}: {e}", path.display()));
                skipped += 1;
                continue;
            }
        };
        let image = frame.view()?;
        if calibrator.add_frame(&image, pose) > 0 {
            used += 1;
        } else {
            skipped += 1;
        }
    }
    bar.finish_and_clear();
    if used == 0 {
        bail!(
            "no frame of {} had a good reference pose and strips in view",
            args.frames.display()
        );
    }
    let (calibrated, report) = calibrator.solve()?;
    println!("{used} frames used, {skipped} skipped");
    println!(
        "{:<10} {:>7} {:>8} {:>8} {:>9} {:>9} {:>10} {:>10}",
        "strip", "windows", "k", "k new", "psi", "psi new", "rms before", "rms after"
    );
    for s in &report {
        println!(
            "{:<10} {:>7} {:>8.4} {:>8.4} {:>9.4} {:>9.4} {:>10.4} {:>10.4}",
            s.name,
            s.windows,
            s.k_before,
            s.k_after,
            s.psi_before,
            s.psi_after,
            s.rms_before,
            s.rms_after
        );
    }
    println!("(phases in rad; rms = window phase residual at the reference poses)");
    for s in report.iter().filter(|s| !s.k_fitted && !args.psi_only) {
        println!(
            "{}: the reference poses are too alike to fit k (its windows' phase excursions \
             spread under a radian); psi fitted alone, k kept",
            s.name
        );
    }
    std::fs::write(&args.out, calibrated.to_toml_string())
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
