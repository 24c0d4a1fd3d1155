//! `groundstation demo`: the whole set on the synthetic camera, no hardware and no
//! files needed.
//!
//! By default the `synth` process flies the built-in descent scenario
//! (capture/scenarios/descent.toml, built into the binary: hover at 0.9 m, descend
//! to 0.32 m), rendering each frame live into shared memory at 20 Hz with its true
//! pose on the reference service; the run ends with the accuracy and latency
//! summary. `--scenario FILE` flies another scenario, `--frames PATH` replays a
//! recording (a PNG directory or an MCAP file) instead.

use std::path::PathBuf;

use shm_config::{SourceConfig, SystemConfig};

/// What the demo runs on.
#[derive(Debug, Clone, Default)]
pub struct DemoSource {
    /// A recording to replay: DIR (DIR/frames/*.png + truth.csv) or FILE.mcap.
    pub frames: Option<PathBuf>,
    /// A scenario (file or built-in name) for the live synthetic camera.
    pub scenario: Option<PathBuf>,
    /// Frames the synthetic camera renders.
    pub count: Option<u64>,
    pub fps: Option<f64>,
    pub as_fast_as_possible: bool,
}

/// The demo's config: the embedded default with the chosen source.
pub fn config(src: &DemoSource) -> anyhow::Result<SystemConfig> {
    let mut cfg = SystemConfig::embedded_default();
    cfg.source = match (&src.frames, &src.scenario) {
        (Some(_), Some(_)) => anyhow::bail!("--frames and --scenario exclude each other"),
        (Some(path), None) => {
            if src.count.is_some() {
                anyhow::bail!("--count is for the synthetic camera; a recording plays whole");
            }
            let is_mcap = path.extension().is_some_and(|e| e == "mcap");
            if is_mcap {
                SourceConfig::Mcap {
                    file: path.clone(),
                    fps: src.fps,
                    looping: false,
                    as_fast_as_possible: src.as_fast_as_possible,
                    publish_truth: true,
                }
            } else {
                SourceConfig::Replay {
                    dir: path.clone(),
                    fps: src.fps,
                    looping: false,
                    as_fast_as_possible: src.as_fast_as_possible,
                    publish_truth: true,
                }
            }
        }
        (None, scenario) => {
            if src.as_fast_as_possible {
                anyhow::bail!(
                    "--as-fast-as-possible replays a recording (--frames PATH); the \
                     synthetic camera runs at its frame rate"
                );
            }
            SourceConfig::Synth {
                scenario: scenario.clone().unwrap_or_else(|| "descent".into()),
                fps: src.fps,
                seed: None,
                frames: src.count,
                looping: false,
                publish_truth: true,
                render_nice: shm_config::config::DEFAULT_RENDER_NICE,
                follow_vehicle: false,
            }
        }
    };
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_demo_flies_the_builtin_descent_live() {
        let cfg = config(&DemoSource::default()).unwrap();
        match &cfg.source {
            SourceConfig::Synth {
                scenario,
                frames: None,
                fps: None,
                publish_truth: true,
                ..
            } => assert_eq!(
                shm_config::config::builtin_scenario(scenario),
                Some("descent")
            ),
            other => panic!("demo source {other:?}"),
        }
        // What the flags choose, and what they refuse.
        let mcap = DemoSource {
            frames: Some("run.mcap".into()),
            ..Default::default()
        };
        assert!(matches!(
            config(&mcap).unwrap().source,
            SourceConfig::Mcap { .. }
        ));
        let dir = DemoSource {
            frames: Some("rec".into()),
            as_fast_as_possible: true,
            ..Default::default()
        };
        assert!(matches!(
            config(&dir).unwrap().source,
            SourceConfig::Replay {
                as_fast_as_possible: true,
                ..
            }
        ));
        let fast_synth = DemoSource {
            as_fast_as_possible: true,
            ..Default::default()
        };
        assert!(config(&fast_synth).is_err());
    }
}
