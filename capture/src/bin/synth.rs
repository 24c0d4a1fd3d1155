//! `synth`: the synthetic camera on the command line (live on the frame service,
//! recordings, single frames).

use anyhow::{Context, Result};
use capture::live::cli::{report, LiveArgs};
use capture::render::{FrameKind, RenderSettings, Renderer};
use capture::shipped::load_scenario;
use capture::synth::{self, FrameInfo, SynthSource};
use clap::{Parser, Subcommand};
use estimator::{Camera, Target};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "synth",
    version,
    about = "Render what the landing camera sees of the moire target, with known truth.",
    after_help = "Scenarios are files or built-ins: descent, hover, wander, grid, faults.\n\
        Examples:\n  \
        synth live descent --prefix gs\n  \
        synth record capture/scenarios/hover.toml --out /tmp/hover\n  \
        synth record capture/scenarios/faults.toml --out /tmp/faults --frames 100\n  \
        synth record capture/scenarios/descent.toml --mcap /tmp/descent.mcap\n  \
        synth record capture/scenarios/rolling.toml --out /tmp/rolling   # rolling shutter\n  \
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
    /// Publish a scenario live on the frame service of a process set (the set's camera).
    Live(LiveArgs),
    /// Record a scenario: DIR/frames/NNNNNN.png and DIR/truth.csv (the samples' format).
    Record {
        /// Scenario file (TOML; see capture/scenarios/) or built-in name.
        scenario: PathBuf,
        /// Output directory (created if missing): frames/NNNNNN.png and truth.csv.
        #[arg(long, required_unless_present = "mcap")]
        out: Option<PathBuf>,
        /// Also (or only) write an MCAP file: /camera/image (foxglove.RawImage) and
        /// /reference (the truth).
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// Number of frames (default: the scenario's `frames`).
        #[arg(long)]
        frames: Option<u64>,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Render one frame from a pose.
    Render(RenderArgs),
    /// Load and validate a scenario and print what it holds.
    Check { scenario: PathBuf },
}

#[derive(clap::Args)]
struct RenderArgs {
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
}

fn record(
    scenario: PathBuf,
    out: Option<PathBuf>,
    mcap: Option<PathBuf>,
    frames: Option<u64>,
    seed: Option<u64>,
) -> Result<()> {
    let mut s =
        load_scenario(&scenario).with_context(|| format!("scenario {}", scenario.display()))?;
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
    let summary = synth::record_to(
        &mut source,
        out.as_deref(),
        mcap.as_deref(),
        n,
        |_: &FrameInfo| bar.inc(1),
    )?;
    bar.finish();
    let places: Vec<String> = out
        .iter()
        .chain(&mcap)
        .map(|p| p.display().to_string())
        .collect();
    let (n, places, kinds) = (summary.frames, places.join(" and "), summary.kinds_text());
    println!("wrote {n} frames to {places} ({kinds})");
    Ok(())
}

fn render(a: RenderArgs) -> Result<()> {
    let pose = synth::parse_pose(&a.pose).map_err(|e| anyhow::anyhow!("--pose {e}"))?;
    let camera = match a.camera {
        Some(p) => Camera::load(p)?,
        None => Camera::default_eyecam(),
    };
    let target = match a.target {
        Some(p) => Target::load(p)?,
        None => Target::default_thesis(),
    };
    let settings = RenderSettings {
        supersampling: a.supersampling,
        ..RenderSettings::default()
    };
    let (w, h) = (camera.width(), camera.height());
    let mut renderer = Renderer::new(camera, target, settings)?;
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(a.seed);
    let fault = renderer.draw_fault(a.fault, &pose, &mut rng)?;
    let frame = renderer.render(&pose, &fault, a.seed)?;
    synth::write_png(&a.out, w, h, &frame.data)?;
    println!("wrote {} ({w}x{h}, {})", a.out.display(), fault.kind());
    Ok(())
}

fn check(path: PathBuf) -> Result<()> {
    print!("{}", synth::describe(&load_scenario(&path)?));
    Ok(())
}

/// `synth live`: setup errors exit with 2, so the launcher does not restart it.
fn live(args: LiveArgs) -> ExitCode {
    match args.setup() {
        Ok(setup) => finish(setup.run().map(|stats| eprintln!("{}", report(&stats)))),
        Err(e) => {
            eprintln!("synth: {e:#}");
            ExitCode::from(shm_config::EXIT_SETUP)
        }
    }
}

fn finish(result: Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("synth: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    finish(match Cli::parse().command {
        Command::Live(args) => return live(args),
        Command::Record {
            scenario,
            out,
            mcap,
            frames,
            seed,
        } => record(scenario, out, mcap, frames, seed),
        Command::Render(a) => render(a),
        Command::Check { scenario } => check(scenario),
    })
}
