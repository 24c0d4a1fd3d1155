//! `synth live`: the command line of the live synthetic camera (kept here so the
//! `synth` binary stays a thin dispatcher).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use shm_config::{Bus, Prefix, SourceConfig, SystemConfig};

use super::{LiveOptions, LiveStats, LiveSynth, RenderPriority};
use crate::shipped::{load_scenario, BUILTIN_SCENARIOS};
use crate::synth::SynthSource;

/// Publish a scenario live on the frame service: each frame rendered straight into
/// shared memory at the scenario's rate, its true pose on the reference service.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    synth live descent --prefix gs          # a built-in scenario\n  \
    synth live capture/scenarios/hover.toml --fps 30 --loop\n  \
    synth live --config config/groundstation.toml   # [source] kind = \"synth\"")]
pub struct LiveArgs {
    /// Scenario file (TOML), or a built-in: descent, hover, wander, grid, faults
    /// (default: the config's [source] scenario).
    pub scenario: Option<PathBuf>,
    /// System config; its [source] (kind = "synth"), [services] and [realtime] are used.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Process-set prefix (overrides the config's).
    #[arg(long)]
    pub prefix: Option<Prefix>,
    /// Frame rate (default: the scenario's `rate`); the motion keeps its speed.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Seed of poses, faults and noise (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Frames of one pass (default: the scenario's `frames`).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Start the scenario again after its last frame.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Do not publish the true poses on the reference service.
    #[arg(long)]
    pub no_truth: bool,
    /// Fly where a simulated vehicle says: each frame takes the newest pose on the
    /// set's vehicle service instead of the scenario's motion (faults, noise and
    /// rate still come from the scenario). Frames before the first pose are
    /// published flagged corrupt.
    #[arg(long)]
    pub follow_vehicle: bool,
    /// Stop after this many frames (all passes together).
    #[arg(long)]
    pub max_frames: Option<u64>,
    /// Wait for an estimator to be up before the first frame (up to --wait-timeout-s).
    #[arg(long)]
    pub wait_for_estimator: bool,
    /// Seconds --wait-for-estimator waits at most; then it starts anyway.
    #[arg(long, default_value_t = 10.0)]
    pub wait_timeout_s: f64,
    /// Nice of the render threads (0..=19; above 0 they also run SCHED_BATCH), so
    /// the estimator always gets its CPU first.
    /// (default: the config's source.render_nice, else 10).
    #[arg(long, value_parser = clap::value_parser!(i32).range(0..=19))]
    pub render_nice: Option<i32>,
}

/// A live camera set up: the bus, the source and how to run it.
pub struct LiveSetup {
    pub bus: Bus,
    pub source: SynthSource,
    pub opts: LiveOptions,
}

impl LiveArgs {
    /// Loads the config and the scenario, builds the renderer and opens the bus.
    /// Every error here is a setup error (restarting cannot help).
    pub fn setup(self) -> anyhow::Result<LiveSetup> {
        let cfg = match &self.config {
            Some(path) => SystemConfig::load(path)?,
            None => SystemConfig::embedded_default(),
        };
        let mut opts = LiveOptions::default();
        let (mut fps, mut seed, mut frames, mut configured) = (None, None, None, None);
        let mut nice = RenderPriority::default().nice;
        if let SourceConfig::Synth {
            scenario,
            fps: f,
            seed: s,
            frames: n,
            looping,
            publish_truth,
            render_nice,
            follow_vehicle,
        } = &cfg.source
        {
            opts.follow_vehicle = *follow_vehicle;
            nice = i32::from(*render_nice);
            (fps, seed, frames) = (*f, *s, *n);
            opts.looping = *looping;
            opts.publish_truth = *publish_truth;
            configured = Some(scenario.clone());
        }
        let Some(scenario) = self.scenario.or(configured) else {
            anyhow::bail!(
                "no scenario: pass SCENARIO (a file or one of {}) or a config with \
                 [source] kind = \"synth\"",
                BUILTIN_SCENARIOS.join(", ")
            );
        };
        // The scenario's errors name the file and the key; their causes are in them.
        let mut s = load_scenario(&scenario).map_err(|e| anyhow::anyhow!("{e}"))?;
        if let Some(seed) = self.seed.or(seed) {
            s = s.with_seed(seed)?;
        }
        if let Some(f) = self.fps.or(fps) {
            if !(f.is_finite() && f > 0.0 && f <= 10_000.0) {
                anyhow::bail!("--fps must be in (0, 10000], got {f}");
            }
            s.rate = f;
        }
        opts.frames = match self.frames.or(frames) {
            Some(0) => anyhow::bail!("--frames must be at least 1"),
            n => n,
        };
        opts.looping |= self.looping;
        opts.publish_truth &= !self.no_truth;
        opts.follow_vehicle |= self.follow_vehicle;
        opts.max_frames = self.max_frames;
        opts.wait_for_estimator = self.wait_for_estimator;
        opts.wait_timeout = Duration::from_secs_f64(self.wait_timeout_s.clamp(0.0, 3600.0));
        opts.priority = RenderPriority {
            nice: self.render_nice.unwrap_or(nice),
        };
        let source = SynthSource::new(s)?;
        if source.frame_bytes() > cfg.services.max_frame_bytes {
            anyhow::bail!(
                "a {}x{} frame is {} bytes, more than services.max_frame_bytes ({})",
                source.width(),
                source.height(),
                source.frame_bytes(),
                cfg.services.max_frame_bytes
            );
        }
        let prefix = self.prefix.unwrap_or_else(|| cfg.prefix());
        let sc = source.scenario();
        eprintln!(
            "synth: {} ({}x{}, {} frames at {} frames/s{}) -> process set `{prefix}`",
            sc.name,
            source.width(),
            source.height(),
            opts.frames.unwrap_or(sc.frames),
            sc.rate,
            if opts.looping { ", looping" } else { "" }
        );
        let bus = Bus::new(&prefix, &cfg.services, "synth").context("opening the bus")?;
        // The publishing thread: real time, like every frame source. The render
        // threads are lowered again when they start (see `pool`).
        shm_config::sched::apply(&cfg.realtime, "synth");
        Ok(LiveSetup { bus, source, opts })
    }
}

impl LiveSetup {
    /// Publishes until the scenario ends or SIGINT/SIGTERM.
    pub fn run(self) -> anyhow::Result<LiveStats> {
        LiveSynth::open(self.source, &self.opts, &self.bus)?.run()
    }
}

/// The closing lines of a run: counts and render time, then (following a vehicle) the
/// camera's latency split into pose age and render.
pub fn report(stats: &LiveStats) -> String {
    let span_s = stats.last_ns.saturating_sub(stats.first_ns) as f64 * 1e-9;
    let n = stats.published.max(1) as f64;
    let mut out = format!(
        "synth: {} frames ({} corrupt, {} of them for a stale vehicle pose, {} late) in {span_s:.3} s; render mean {:.1} ms, max {:.1} ms{}",
        stats.published,
        stats.corrupt,
        stats.stale,
        stats.late,
        stats.render_total_ns as f64 / n * 1e-6,
        stats.render_max_ns as f64 * 1e-6,
        if stats.interrupted { ", interrupted" } else { "" }
    );
    if stats.timing.exposure_to_sent().is_some() {
        out += "\nsynth: ";
        out += &stats.timing.describe();
    }
    out
}
