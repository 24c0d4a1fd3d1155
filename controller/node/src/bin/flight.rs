//! `flight`: lock-stepped simulated landings (the `flight` library) from the command
//! line: one flight with its log, summary and plots, or a sweep over seeds.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use flight::{
    fly, plot_flight, sweep_with_logs, write_csv, write_mcap, EstimateDelay, FlightConfig,
    ScenarioKind, Summary, SummaryOptions,
};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "flight",
    about = "Simulated landings on the moire target, lock-stepped and faster than real time",
    long_about = "Flies the simulated x500 quadrotor (vehicle-sim) over the target on a simulated clock: \
the synthetic camera renders each frame from the true pose (with the scenario's faults), the moire \
estimator turns it into a pose, the landing controller steers, and every figure is judged against \
the simulator's truth. The same libraries as the real-time process set.",
    after_help = "Examples:\n  flight run --scenario static --seed 3 --faults --out /tmp/static\n  \
flight run --scenario moving --latency-ms 100 --out /tmp/moving100\n  \
flight run --scenario hover --out /tmp/hover                 # 60 s hover, RMS per axis\n  \
flight sweep --scenario moving --seeds 50 --faults --out /tmp/sweep\n\n\
Scenarios (thesis chapter 5): hover at 0.90 m over (0.1575, 0.0597); static: land on a surface \
0.60 m above the target; moving: land on the carrier 0.45 m above the target at 0.3 m/s along Y, \
reversing; moving-fast: 0.6 m/s with 2 m/s^2 reversals.\nSetup errors exit with status 2."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One flight: writes DIR/frames.csv, steps.csv, touchdown.csv, DIR/flight.mcap
    /// (Foxglove: /truth, /pose, /pose/stats, /controller, /touchdown on the simulated
    /// clock), summary.txt and DIR/plots/flight.{png,svg}, and prints the summary.
    Run {
        #[command(flatten)]
        flight: FlightArgs,
        /// Seed of the wind, faults and noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory.
        #[arg(long, default_value = "flight-out")]
        out: PathBuf,
    },
    /// Seeds 1..=N of one scenario: a summary per seed and the aggregate, in DIR/sweep.txt.
    Sweep {
        #[command(flatten)]
        flight: FlightArgs,
        /// Number of seeds (1 to N).
        #[arg(long, default_value_t = 10)]
        seeds: u64,
        #[arg(long, default_value = "flight-sweep")]
        out: PathBuf,
        /// Also write each seed's log as DIR/seed-N/flight.mcap.
        #[arg(long)]
        mcap: bool,
    },
}

#[derive(Args)]
struct FlightArgs {
    /// hover, static, moving or moving-fast.
    #[arg(long, default_value = "static")]
    scenario: ScenarioKind,
    /// About 8 % faulted frames with blackouts (as capture/scenarios/faults8.toml).
    #[arg(long)]
    faults: bool,
    /// Latency added between capture and the controller, ms (thesis: 50-100).
    #[arg(long, default_value_t = 0.0)]
    latency_ms: f64,
    /// Calm air instead of light gusts.
    #[arg(long)]
    calm: bool,
    /// A fixed estimate time, ms, instead of the measured one (bit-reproducible runs).
    #[arg(long)]
    estimate_ms: Option<f64>,
    /// Limit of simulated time, s.
    #[arg(long)]
    duration_s: Option<f64>,
    /// A flight TOML (FlightConfig keys: [controller], [world] overrides, ...); the
    /// flags above override its values.
    #[arg(long)]
    config: Option<PathBuf>,
}

impl FlightArgs {
    fn config(&self) -> anyhow::Result<FlightConfig> {
        let mut cfg = match &self.config {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("cannot read {}", p.display()))?;
                FlightConfig::from_toml_str(&text)?
            }
            None => FlightConfig::new(self.scenario),
        };
        cfg.scenario = self.scenario;
        cfg.faults |= self.faults;
        cfg.added_latency_ms = self.latency_ms;
        cfg.wind &= !self.calm;
        if let Some(ms) = self.estimate_ms {
            cfg.estimate_delay = EstimateDelay::Fixed { ms };
        }
        cfg.duration_s = self.duration_s.or(cfg.duration_s);
        cfg.resolve()?;
        Ok(cfg)
    }
}

fn bar(len: u64, unit: &str) -> ProgressBar {
    let b = ProgressBar::new(len);
    let template = format!("{{bar:40}} {{pos}}/{{len}} {unit} {{elapsed}} (eta {{eta}}) {{msg}}");
    b.set_style(
        ProgressStyle::with_template(&template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b
}

fn run(flight: &FlightArgs, seed: u64, out: &std::path::Path) -> anyhow::Result<()> {
    let cfg = FlightConfig {
        seed,
        ..flight.config()?
    };
    let duration = cfg.resolve()?.duration_s;
    let pb = bar((duration * 10.0).ceil() as u64, "x0.1 s sim");
    let log = fly(&cfg, |p| {
        pb.set_position((p.t_s * 10.0) as u64);
        pb.set_message(format!("{:?}", p.mode).to_lowercase());
    })?;
    pb.finish_and_clear();
    let summary = Summary::from_log(&log, SummaryOptions::for_scenario(cfg.scenario));
    write_csv(&log, out)?;
    let (mcap, _) = write_mcap(&log, out)?;
    let plots = plot_flight(&log, &out.join("plots"))?;
    let text = summary.to_string();
    std::fs::write(out.join("summary.txt"), &text)
        .with_context(|| format!("cannot write {}", out.display()))?;
    print!("{text}");
    println!(
        "wrote {}/{{frames,steps,touchdown}}.csv, summary.txt, {}, {}",
        out.display(),
        mcap.display(),
        plots[0].display()
    );
    Ok(())
}

fn sweep_cmd(flight: &FlightArgs, seeds: u64, out: &PathBuf, mcap: bool) -> anyhow::Result<()> {
    anyhow::ensure!((1..=10_000).contains(&seeds), "--seeds must be 1 to 10000");
    let cfg = flight.config()?;
    let seeds: Vec<u64> = (1..=seeds).collect();
    let pb = bar(seeds.len() as u64, "flights");
    let started = std::time::Instant::now();
    let progress = |p: &flight::SweepProgress| {
        pb.set_position(p.index as u64);
        pb.set_message(format!("seed {} t {:.1} s", p.seed, p.flight.t_s));
    };
    let report = sweep_with_logs(&cfg, &seeds, progress, |log| -> anyhow::Result<()> {
        if mcap {
            write_mcap(log, &out.join(format!("seed-{}", log.config.seed)))?;
        }
        Ok(())
    })?;
    pb.finish_and_clear();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let text = format!(
        "{report}took {:.1} s wall clock\n",
        started.elapsed().as_secs_f64()
    );
    std::fs::write(out.join("sweep.txt"), &text)
        .with_context(|| format!("cannot write {}", out.display()))?;
    print!("{text}");
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run { flight, seed, out } => run(flight, *seed, out),
        Command::Sweep {
            flight,
            seeds,
            out,
            mcap,
        } => sweep_cmd(flight, *seeds, out, *mcap),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("flight: {e:#}");
            ExitCode::from(2)
        }
    }
}
