//! `estimator offline`: every frame of a recorded set to a pose CSV.

use anyhow::Context;
use estimator::records::{
    integer_source_name, list_frames, read_png, read_truth, PoseWriter, TruthRow,
};
use estimator::{Estimator, EstimatorOptions, Method, Pose, Reason};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::{BTreeMap, HashMap};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `estimator offline`.
#[derive(clap::Args)]
#[command(
    after_help = "Example:\n  estimator offline --frames samples/flight --out moire.csv \\\n      --reference samples/flight/truth.csv --method moire\n\n\
Writes one row per frame in input order (valid=0 rows carry the reason), then prints how\n\
the fringe integers were obtained and the time of estimation alone (decoding excluded)."
)]
pub struct Args {
    /// Recorded set: DIR/frames/*.png (or DIR/*.png), processed in file-name order.
    #[arg(long)]
    frames: PathBuf,
    /// Pose CSV to write.
    #[arg(long)]
    out: PathBuf,
    /// Camera file (ROS or OpenCV YAML); default: the built-in eye camera.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Target file (TOML); default: the built-in thesis target.
    #[arg(long)]
    target: Option<PathBuf>,
    /// External reference poses (truth.csv format), as the thesis used Vicon: handed to
    /// the estimator with each frame; the solvers use them only to seed the fringe
    /// integers on (re-)acquisition. Their t_ns also time-stamp the frames.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Estimation method: thesis, lights or moire.
    #[arg(long, default_value = "moire")]
    method: Method,
    /// Frame rate used for time stamps when no reference gives them, frames per second.
    #[arg(long, default_value_t = 20.0)]
    fps: f64,
    /// Rolling-shutter readout of the camera, first row to last, milliseconds (0: a
    /// global shutter). Each row r of H is taken as exposed at
    /// t + (r - (H-1)/2) * readout / H and the poses are the middle row's.
    #[arg(long, default_value_t = 0.0)]
    readout_ms: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let camera = super::load_camera(args.camera.as_deref())?;
    let target = super::load_target(args.target.as_deref())?;
    anyhow::ensure!(
        args.fps.is_finite() && args.fps > 0.0,
        "--fps must be positive"
    );
    anyhow::ensure!(
        args.readout_ms.is_finite() && (0.0..=200.0).contains(&args.readout_ms),
        "--readout-ms must be 0 to 200 ms"
    );
    let reference: HashMap<u64, TruthRow> = match &args.reference {
        Some(p) => read_truth(p)?.into_iter().map(|r| (r.frame, r)).collect(),
        None => HashMap::new(),
    };
    let frames = list_frames(&args.frames)?;
    anyhow::ensure!(
        !frames.is_empty(),
        "{}: no PNG frames",
        args.frames.display()
    );
    let mut writer = PoseWriter::create(&args.out)?;
    let options = EstimatorOptions {
        readout_s: args.readout_ms * 1e-3,
        ..EstimatorOptions::default()
    };
    let mut est = Estimator::new(camera, target, args.method, options);

    let bar = ProgressBar::new(frames.len() as u64);
    if !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames {elapsed} (eta {eta}) {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut times_ns: Vec<u64> = Vec::with_capacity(frames.len());
    let mut outcomes: BTreeMap<String, usize> = BTreeMap::new();
    let (mut valid, mut reacquired) = (0usize, 0usize);
    for (n, path) in &frames {
        let reference_row = reference.get(n);
        let t_ns = reference_row
            .map(|r| r.t_ns)
            .unwrap_or_else(|| (*n as f64 * 1e9 / args.fps).round() as u64);
        let reference_pose: Option<&Pose> = reference_row.map(|r| &r.pose);
        let estimate = match read_png(path) {
            Ok(frame) => match frame.view() {
                Ok(image) => {
                    let t0 = Instant::now();
                    let e = est.estimate(&image, t_ns, reference_pose);
                    times_ns.push(t0.elapsed().as_nanos() as u64);
                    e
                }
                Err(e) => {
                    report(&bar, format!("frame {n}: {e}"));
                    Err(Reason::BadFrame)
                }
            },
            Err(e) => {
                report(&bar, format!("frame {n}: {e}"));
                Err(Reason::BadFrame)
            }
        };
        let lights_rms = est.last_lights().map(|l| l.fit.rms_px);
        writer
            .write(*n, t_ns, &estimate, lights_rms)
            .with_context(|| format!("writing {}", args.out.display()))?;
        let key = match &estimate {
            Ok(fix) => {
                valid += 1;
                reacquired += fix.reacquired as usize;
                format!("pose, integers {}", integer_source_name(fix.integers))
            }
            Err(r) => format!("no pose: {r}"),
        };
        *outcomes.entry(key).or_default() += 1;
        bar.inc(1);
    }
    writer.flush()?;
    bar.finish_and_clear();

    println!(
        "{}: {valid} of {} frames with a pose ({} method), {reacquired} (re-)acquisitions -> {}",
        args.frames.display(),
        frames.len(),
        args.method,
        args.out.display()
    );
    for (what, count) in &outcomes {
        println!("  {count:>6}  {what}");
    }
    if !times_ns.is_empty() {
        times_ns.sort_unstable();
        let pick = |q: f64| times_ns[((times_ns.len() - 1) as f64 * q).round() as usize];
        println!(
            "estimation time per frame (decoding excluded): median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            pick(0.5) as f64 * 1e-6,
            pick(0.99) as f64 * 1e-6,
            pick(1.0) as f64 * 1e-6
        );
    }
    Ok(())
}

/// Prints above the progress bar, or to stderr when the bar is hidden (not a terminal).
fn report(bar: &ProgressBar, message: String) {
    if bar.is_hidden() {
        eprintln!("{message}");
    } else {
        bar.println(message);
    }
}
