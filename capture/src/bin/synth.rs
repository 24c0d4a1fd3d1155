//! `synth`: the synthetic camera on the command line (recordings and single frames).

use anyhow::{bail, Context, Result};
use capture::render::{FrameKind, RenderSettings, Renderer};
use capture::scenario::Scenario;
use capture::synth::{self, FrameInfo, SynthSource};
use clap::{Parser, Subcommand};
use estimator::{Camera, Pose, Target};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "synth",
    version,
    about = "Render what the landing camera sees of the moire target, with known truth.",
    after_help = "Examples:\n  \
        synth record capture/scenarios/hover.toml --out /tmp/hover\n  \
        synth record capture/scenarios/faults.toml --out /tmp/faults --frames 100\n  \
        synth render --pose 0.1075,0.1397,0.6,0,0,0 --out level.png\n  \
        synth render --pose 0.1,0.15,0.4,0.05,-0.03,0.2 --fault snow --out snow.png\n  \
        synth check capture/scenarios/grid.toml"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Record a scenario: DIR/frames/NNNNNN.png and DIR/truth.csv (the samples' format).
    Record {
        /// Scenario file (TOML; see capture/scenarios/).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Number of frames (default: the scenario's `frames`).
        #[arg(long)]
        frames: Option<u64>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Render one frame from a pose.
    Render {
        /// Camera pose in the target frame: x,y,z (m), roll,pitch,yaw (rad).
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Fault to render: good, snow, tint, redblob, black.
        #[arg(long, default_value = "good")]
        fault: FrameKind,
        /// Camera file (ROS or OpenCV YAML; default: the eye camera).
        #[arg(long)]
        camera: Option<PathBuf>,
        /// Target file (default: the thesis target).
        #[arg(long)]
        target: Option<PathBuf>,
        /// Samples per pixel side.
        #[arg(long, default_value_t = 4)]
        supersampling: usize,
        /// Noise and fault seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Load and validate a scenario and print what it holds.
    Check { scenario: PathBuf },
}

fn parse_pose(text: &str) -> Result<Pose> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--pose `{text}`: expected six numbers x,y,z,roll,pitch,yaw"))?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        bail!("--pose `{text}`: expected six finite numbers x,y,z,roll,pitch,yaw (m, rad)");
    }
    Ok(Pose::from_rpy(
        Vector3::new(v[0], v[1], v[2]),
        v[3],
        v[4],
        v[5],
    ))
}

fn record(scenario: PathBuf, out: PathBuf, frames: Option<u64>, seed: Option<u64>) -> Result<()> {
    let mut s =
        Scenario::load(&scenario).with_context(|| format!("scenario {}", scenario.display()))?;
    if let Some(seed) = seed {
        s = s.with_seed(seed)?;
    }
    let n = frames.unwrap_or(s.frames);
    let name = s.name.clone();
    let mut source = SynthSource::new(s)?;
    let bar = ProgressBar::new(n);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(format!("recording {name}"));
    let summary = synth::record(&mut source, &out, n, |_: &FrameInfo| bar.inc(1))?;
    bar.finish();
    let kinds: Vec<String> = FrameKind::ALL
        .iter()
        .zip(summary.kinds)
        .filter(|(_, c)| *c > 0)
        .map(|(k, c)| format!("{k} {c}"))
        .collect();
    println!(
        "wrote {} frames to {} ({})",
        summary.frames,
        out.display(),
        kinds.join(", ")
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn render(
    pose: String,
    out: PathBuf,
    fault: FrameKind,
    camera: Option<PathBuf>,
    target: Option<PathBuf>,
    supersampling: usize,
    seed: u64,
) -> Result<()> {
    let pose = parse_pose(&pose)?;
    let camera = match camera {
        Some(p) => Camera::load(p)?,
        None => Camera::default_eyecam(),
    };
    let target = match target {
        Some(p) => Target::load(p)?,
        None => Target::default_thesis(),
    };
    let settings = RenderSettings {
        supersampling,
        ..RenderSettings::default()
    };
    let (w, h) = (camera.width(), camera.height());
    let mut renderer = Renderer::new(camera, target, settings)?;
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    let fault = renderer.draw_fault(fault, &pose, &mut rng)?;
    let frame = renderer.render(&pose, &fault, seed)?;
    synth::write_png(&out, w, h, &frame.data)?;
    println!("wrote {} ({w}x{h}, {})", out.display(), fault.kind());
    Ok(())
}

fn check(path: PathBuf) -> Result<()> {
    let s = Scenario::load(&path)?;
    println!(
        "{}: {} frames at {} frames/s ({:.2} s), seed {}, camera {}x{}, target {}",
        s.name,
        s.frames,
        s.rate,
        s.frames as f64 / s.rate,
        s.seed,
        s.camera.width(),
        s.camera.height(),
        s.target.name
    );
    let mut schedule = s.schedule();
    let mut counts = [0u64; 5];
    for _ in 0..s.frames {
        let k = schedule.next_kind();
        counts[FrameKind::ALL.iter().position(|x| *x == k).unwrap_or(0)] += 1;
    }
    for (k, c) in FrameKind::ALL.iter().zip(counts) {
        println!("  {k:8} {c}");
    }
    let (lo, hi) = (0..s.frames)
        .map(|f| s.pose(f).position.z)
        .fold((f64::MAX, f64::MIN), |(a, b), z| (a.min(z), b.max(z)));
    println!("  height {lo:.3} .. {hi:.3} m");
    Ok(())
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Record {
            scenario,
            out,
            frames,
            seed,
        } => record(scenario, out, frames, seed),
        Command::Render {
            pose,
            out,
            fault,
            camera,
            target,
            supersampling,
            seed,
        } => render(pose, out, fault, camera, target, supersampling, seed),
        Command::Check { scenario } => check(scenario),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("synth: {e:#}");
            ExitCode::FAILURE
        }
    }
}
