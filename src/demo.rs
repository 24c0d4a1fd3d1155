//! `groundstation demo`: the whole set on frames the project renders itself.
//!
//! The embedded descent scenario (capture/scenarios/descent.toml: hover at 0.9 m,
//! descend to 0.32 m) is rendered once by the `synth` binary into a cache beside the
//! executables, then replayed at its recorded 20 Hz with its truth on the reference
//! service; the run ends with the accuracy and latency summary.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;
use shm_config::{SourceConfig, SystemConfig};

use crate::binaries;

/// The scenario the demo renders.
const SCENARIO: &str = include_str!("../capture/scenarios/descent.toml");

/// Frames for the demo: `dir` if given, else the rendered scenario (cached).
pub fn frames(dir: Option<PathBuf>, count: u64) -> anyhow::Result<PathBuf> {
    if let Some(d) = dir {
        return Ok(d);
    }
    let cache = binaries::bin_dir()?.join(format!("demo-frames/descent-{count}"));
    if cache.join("truth.csv").is_file() && cache.join("frames").is_dir() {
        return Ok(cache);
    }
    let synth = binaries::require("synth")?;
    std::fs::create_dir_all(&cache).with_context(|| format!("creating {}", cache.display()))?;
    let scenario = cache.join("scenario.toml");
    std::fs::write(&scenario, SCENARIO).context("writing the demo scenario")?;
    eprintln!(
        "groundstation: rendering {count} demo frames into {} (once)...",
        cache.display()
    );
    let status = Command::new(&synth)
        .arg("record")
        .arg(&scenario)
        .arg("--out")
        .arg(&cache)
        .arg("--frames")
        .arg(count.to_string())
        .status()
        .with_context(|| format!("running {}", synth.display()))?;
    if !status.success() {
        let _ = std::fs::remove_file(cache.join("truth.csv"));
        anyhow::bail!("rendering the demo frames failed ({status})");
    }
    Ok(cache)
}

/// The demo's config: the embedded default replaying `dir`.
pub fn config(dir: &Path, fps: Option<f64>, as_fast_as_possible: bool) -> SystemConfig {
    let mut cfg = SystemConfig::embedded_default();
    cfg.source = SourceConfig::Replay {
        dir: dir.to_path_buf(),
        fps,
        looping: false,
        as_fast_as_possible,
        publish_truth: true,
    };
    cfg
}
