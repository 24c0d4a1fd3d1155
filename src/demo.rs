//! `groundstation demo`: the whole set on the synthetic camera, no hardware and no
//! files needed.
//!
//! By default it flies the closed loop of the thesis's chapter 5: the simulated x500
//! lands on the moving carrier by the moire target alone (config/flight-moving.toml,
//! built into the binary); `--flight static|hover` flies the other two flights.
//! `--scenario FILE` instead moves the synthetic camera along a scenario with no
//! vehicle (the estimator alone, e.g. the built-in descent), and `--frames PATH`
//! replays a recording (a PNG directory or an MCAP file).

use std::path::PathBuf;

use shm_config::{SourceConfig, SystemConfig};

/// The simulated flights of the thesis's chapter 5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Flight {
    /// Land on the carrier moving at 0.3 m/s along Y, reversing (surface 45 cm up).
    #[default]
    Moving,
    /// Land on a static surface 60 cm above the target.
    Static,
    /// Hover 90 cm above the commanded point for 60 s.
    Hover,
}

impl Flight {
    /// The flight's system config (the files of config/, built in).
    pub fn config_text(self) -> &'static str {
        match self {
            Flight::Moving => include_str!("../config/flight-moving.toml"),
            Flight::Static => include_str!("../config/flight-static.toml"),
            Flight::Hover => include_str!("../config/flight-hover.toml"),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Flight::Moving => "moving landing",
            Flight::Static => "static landing",
            Flight::Hover => "hover",
        }
    }
}

/// The config of a simulated flight, with the options the demo's flags set.
pub fn flight_config(
    flight: Flight,
    faults: bool,
    added_latency_ms: Option<f64>,
) -> anyhow::Result<SystemConfig> {
    let mut cfg = SystemConfig::from_toml_str(flight.config_text(), flight.name())?;
    if faults {
        if let SourceConfig::Synth { scenario, .. } = &mut cfg.source {
            // The built-in hover with snow, casts, clutter, black frames, blackouts.
            *scenario = "faults".into();
        }
    }
    if let Some(ms) = added_latency_ms {
        cfg.controller.added_latency_ms = ms;
    }
    Ok(cfg)
}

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
