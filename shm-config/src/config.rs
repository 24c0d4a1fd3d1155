//! The system config: one TOML file describes the whole process set.
//!
//! Every process (launcher, frame source, estimator, monitor) reads the same file, so
//! they agree on service limits and on the prefix by construction. Unknown keys are
//! errors (a misspelt `fsp = 20` must not silently run at the recorded rate), and so
//! are bad values; both messages name the key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::names::Prefix;

pub mod bridge;
pub mod flight;
mod services;
pub use bridge::{BridgeConfig, GpsInput, GpsLink, MocapInput, Placement};
pub use flight::{ControllerProcess, MavlinkOutput, VehicleProcess};
pub use services::ServiceLimits;

/// The config `groundstation demo` and the tests start from (no paths in it).
pub const EMBEDDED_DEFAULT: &str = include_str!("default.toml");

/// Why a config could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("config {origin}: `{key}` {why}")]
    Invalid {
        origin: String,
        key: &'static str,
        why: String,
    },
}

/// The whole process set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    /// Prefix of every service and shared-memory file of this set; `--prefix` overrides.
    #[serde(default = "default_prefix")]
    pub prefix: String,
    #[serde(default)]
    pub services: ServiceLimits,
    #[serde(default)]
    pub calibration: Calibration,
    pub source: SourceConfig,
    #[serde(default)]
    pub estimator: EstimatorConfig,
    #[serde(default)]
    pub budgets: Budgets,
    #[serde(default)]
    pub monitor: MonitorConfig,
    #[serde(default)]
    pub supervisor: SupervisorConfig,
    #[serde(default)]
    pub realtime: RealtimeConfig,
    #[serde(default)]
    pub bridge: BridgeConfig,
    #[serde(default)]
    pub controller: ControllerProcess,
    #[serde(default)]
    pub vehicle: VehicleProcess,
}

/// Scheduling of the time-critical processes (frame source and estimator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority 1..=99; 0 leaves the normal scheduler.
    pub priority: u8,
    /// mlockall: no page faults on the frame path.
    pub lock_memory: bool,
    /// Hold a PM QoS request on /dev/cpu_dma_latency while the process lives: idle
    /// CPUs must be able to wake within `cpu_wakeup_latency_us`.
    pub limit_cpu_wakeup: bool,
    /// The wake-up latency requested, us. 0 keeps idle CPUs polling instead of
    /// halting: a sleeping estimator then wakes in microseconds, not the 0.1 ms a
    /// halted (virtual) CPU takes, at the price of idle CPUs that never power down.
    pub cpu_wakeup_latency_us: u32,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            priority: 10,
            lock_memory: true,
            limit_cpu_wakeup: true,
            cpu_wakeup_latency_us: 0,
        }
    }
}

fn default_prefix() -> String {
    crate::names::DEFAULT_PREFIX.to_string()
}

/// Camera and target files; absent means the estimator's embedded defaults
/// (eyecam 640x480, the thesis target).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    pub camera: Option<PathBuf>,
    pub target: Option<PathBuf>,
    /// The camera's rolling-shutter readout, first row to last, ms (0: a global
    /// shutter): a property of the camera beside its calibration file
    /// (CONVENTIONS.md, "Time of a frame").
    #[serde(default)]
    pub readout_ms: f64,
}

/// Where frames come from. The launcher starts the matching publisher process:
/// `replay` for `replay` and `mcap`, `synth live` for `synth`, `camera` for `v4l`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum SourceConfig {
    /// A directory of PNG frames (`DIR/frames/*.png`, optional `DIR/truth.csv`).
    Replay {
        dir: PathBuf,
        /// Fixed rate; absent: the recorded rate (truth.csv `t_ns`), else 20 Hz.
        #[serde(default)]
        fps: Option<f64>,
        #[serde(default, rename = "loop")]
        looping: bool,
        /// Decode everything first, then publish back-to-back, one frame in flight.
        #[serde(default)]
        as_fast_as_possible: bool,
        /// Publish truth.csv poses on the reference service.
        #[serde(default = "yes")]
        publish_truth: bool,
    },
    /// An MCAP recording: `foxglove.RawImage` channels are the frames, the
    /// `/reference` channel (as `record` writes it) the truth.
    Mcap {
        file: PathBuf,
        /// Fixed rate; absent: the recorded rate (the images' capture stamps).
        #[serde(default)]
        fps: Option<f64>,
        #[serde(default, rename = "loop")]
        looping: bool,
        #[serde(default)]
        as_fast_as_possible: bool,
        /// Publish the recording's `/reference` poses on the reference service.
        #[serde(default = "yes")]
        publish_truth: bool,
    },
    /// The synthetic camera rendering a scenario live, at the scenario's rate.
    Synth {
        /// A scenario file (`*.toml`), or the name of a built-in scenario
        /// ([`BUILTIN_SCENARIOS`], the files of capture/scenarios/).
        scenario: PathBuf,
        /// Frame rate; absent: the scenario's `rate`.
        #[serde(default)]
        fps: Option<f64>,
        /// Seed of poses, faults and noise; absent: the scenario's.
        #[serde(default)]
        seed: Option<u64>,
        /// Frames to publish (each pass of a loop); absent: the scenario's `frames`.
        #[serde(default)]
        frames: Option<u64>,
        #[serde(default, rename = "loop")]
        looping: bool,
        /// Publish each frame's true pose on the reference service.
        #[serde(default = "yes")]
        publish_truth: bool,
        /// Nice of the render threads, 0..=19 (above 0 also SCHED_BATCH): rendering
        /// takes both cores for ~13 ms a frame and must leave the estimator its CPU.
        #[serde(default = "default_render_nice")]
        render_nice: u8,
        /// Fly where a simulated vehicle says: each frame takes the newest pose on
        /// the vehicle service instead of the scenario's motion.
        #[serde(default)]
        follow_vehicle: bool,
    },
    /// A V4L2 camera.
    V4l {
        device: PathBuf,
        width: u32,
        height: u32,
        #[serde(default = "default_fps")]
        fps: f64,
        /// What the camera sends ([`CAMERA_PIXEL_FORMATS`]); frames are published as RGB8.
        #[serde(default = "default_pixel_format")]
        pixel_format: String,
    },
}

/// Scenarios built into the `synth` binary, by name (capture/scenarios/NAME.toml).
pub const BUILTIN_SCENARIOS: [&str; 5] = ["descent", "hover", "wander", "grid", "faults"];

/// Camera pixel formats of a `v4l` source (case-insensitive): YUYV 4:2:2 and motion JPEG.
pub const CAMERA_PIXEL_FORMATS: [&str; 4] = ["yuyv", "yuy2", "mjpg", "mjpeg"];

/// The built-in scenario `scenario` names, if it names one: a value without the
/// `.toml` of a scenario file.
pub fn builtin_scenario(scenario: &Path) -> Option<&'static str> {
    let name = scenario.to_str()?;
    BUILTIN_SCENARIOS.into_iter().find(|b| *b == name)
}

fn yes() -> bool {
    true
}
fn default_fps() -> f64 {
    20.0
}
/// Default nice of the synthetic camera's render threads.
pub const DEFAULT_RENDER_NICE: u8 = 10;

fn default_render_nice() -> u8 {
    DEFAULT_RENDER_NICE
}
fn default_pixel_format() -> String {
    "yuyv".to_string()
}

/// The estimator process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// thesis, lights or moire.
    pub method: String,
    /// Hand reference poses to the estimator (to seed fringe integers, as the thesis
    /// used Vicon).
    pub use_reference: bool,
    /// A reference further than this from the frame's capture time is not used, ns.
    pub reference_max_age_ns: u64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            method: "moire".to_string(),
            use_reference: false,
            reference_max_age_ns: 25_000_000,
        }
    }
}

/// Latency budgets the monitor reports against, ns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Budgets {
    /// The ground station's share: frame sent on the frame service -> pose sent (the
    /// camera's exposure-to-delivery time is the camera's, reported apart).
    pub capture_to_pose_ns: u64,
    pub estimate_ns: u64,
}

impl Default for Budgets {
    fn default() -> Self {
        Self {
            capture_to_pose_ns: 2_000_000,
            estimate_ns: 1_500_000,
        }
    }
}

/// The latency monitor (`perf monitor`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorConfig {
    pub enabled: bool,
    /// Seconds between printed summaries.
    pub report_period_s: f64,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            report_period_s: 1.0,
        }
    }
}

/// How the launcher restarts and stops its processes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// First restart delay, doubled after each crash up to `restart_backoff_max_ms`.
    pub restart_backoff_ms: u64,
    pub restart_backoff_max_ms: u64,
    /// A process that ran this long is considered healthy again (backoff resets).
    pub healthy_after_ms: u64,
    /// Crashes after which the launcher gives up on a process (0: never).
    pub max_restarts: u32,
    /// Time a process gets to exit after SIGTERM before SIGKILL.
    pub shutdown_grace_ms: u64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            restart_backoff_ms: 100,
            restart_backoff_max_ms: 5_000,
            healthy_after_ms: 10_000,
            max_restarts: 20,
            shutdown_grace_ms: 3_000,
        }
    }
}

impl SystemConfig {
    /// Reads and checks a config file; relative paths in it are resolved against
    /// the file's directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut cfg = Self::from_toml_str(&text, &path.display().to_string())?;
        if let Some(dir) = path.parent() {
            cfg.resolve_paths(dir);
        }
        Ok(cfg)
    }

    /// Parses and checks a config; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// The embedded default: the synthetic camera on the built-in descent.
    pub fn embedded_default() -> Self {
        Self::from_toml_str(EMBEDDED_DEFAULT, "<embedded default>")
            .expect("the embedded default config is valid (tested)")
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The validated prefix.
    pub fn prefix(&self) -> Prefix {
        Prefix::new(&self.prefix).unwrap_or_default()
    }

    /// Makes the relative paths of the config relative to `dir`.
    pub fn resolve_paths(&mut self, dir: &Path) {
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        if let Some(p) = self.calibration.camera.as_mut() {
            fix(p)
        }
        if let Some(p) = self.calibration.target.as_mut() {
            fix(p)
        }
        match &mut self.source {
            SourceConfig::Replay { dir: d, .. } => fix(d),
            SourceConfig::Mcap { file, .. } => fix(file),
            SourceConfig::Synth { scenario, .. } if builtin_scenario(scenario).is_none() => {
                fix(scenario)
            }
            SourceConfig::Synth { .. } => {}
            SourceConfig::V4l { .. } => {}
        }
    }

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &'static str, why: String| ConfigError::Invalid {
            origin: origin.to_string(),
            key,
            why,
        };
        Prefix::new(&self.prefix).map_err(|e| bad("prefix", e.why.to_string()))?;
        self.services.validate(&bad)?;
        let readout = self.calibration.readout_ms;
        if !(readout.is_finite() && (0.0..=200.0).contains(&readout)) {
            return Err(bad(
                "calibration.readout_ms",
                format!("must be 0 (a global shutter) to 200 ms, got {readout}"),
            ));
        }
        let fps_ok = |f: f64| f.is_finite() && f > 0.0 && f <= 10_000.0;
        let bad_fps = |f: f64| bad("source.fps", format!("must be in (0, 10000], got {f}"));
        match &self.source {
            SourceConfig::Replay { fps: Some(f), .. } | SourceConfig::Mcap { fps: Some(f), .. }
                if !fps_ok(*f) =>
            {
                return Err(bad_fps(*f));
            }
            SourceConfig::Replay {
                fps: Some(_),
                as_fast_as_possible: true,
                ..
            }
            | SourceConfig::Mcap {
                fps: Some(_),
                as_fast_as_possible: true,
                ..
            } => {
                return Err(bad(
                    "source.fps",
                    "cannot be set with as_fast_as_possible (no rate: back-to-back)".into(),
                ));
            }
            SourceConfig::Synth {
                scenario,
                fps,
                frames,
                render_nice,
                ..
            } => {
                if let Some(f) = fps.filter(|f| !fps_ok(*f)) {
                    return Err(bad_fps(f));
                }
                if *render_nice > 19 {
                    return Err(bad(
                        "source.render_nice",
                        format!("must be 0..=19, got {render_nice}"),
                    ));
                }
                if let Some(n) = frames.filter(|n| *n == 0 || *n > 100_000_000) {
                    return Err(bad("source.frames", format!("must be 1..=1e8, got {n}")));
                }
                let is_file = scenario.extension().is_some_and(|e| e == "toml");
                if !is_file && builtin_scenario(scenario).is_none() {
                    return Err(bad(
                        "source.scenario",
                        format!(
                            "`{}` is neither a scenario file (*.toml) nor a built-in scenario ({})",
                            scenario.display(),
                            BUILTIN_SCENARIOS.join(", ")
                        ),
                    ));
                }
            }
            SourceConfig::V4l {
                width,
                height,
                fps,
                pixel_format,
                ..
            } => {
                if !fps_ok(*fps) {
                    return Err(bad_fps(*fps));
                }
                let format = pixel_format.to_ascii_lowercase();
                if !CAMERA_PIXEL_FORMATS.contains(&format.as_str()) {
                    return Err(bad(
                        "source.pixel_format",
                        format!(
                            "`{pixel_format}` is not a camera format (yuyv or mjpg; \
                             frames are converted to RGB8)"
                        ),
                    ));
                }
                if format.starts_with("yuy") && width % 2 != 0 {
                    return Err(bad(
                        "source.width",
                        format!("YUYV needs an even width, got {width}"),
                    ));
                }
                // Published converted to RGB8, whatever the camera sends.
                let bytes = (*width as usize) * (*height as usize) * 3;
                if *width == 0 || *height == 0 || bytes > self.services.max_frame_bytes {
                    return Err(bad(
                        "source.width",
                        format!(
                            "{width}x{height} RGB8 needs {bytes} bytes, services.max_frame_bytes is {}",
                            self.services.max_frame_bytes
                        ),
                    ));
                }
            }
            _ => {}
        }
        if !matches!(
            self.estimator.method.as_str(),
            "thesis" | "lights" | "moire"
        ) {
            return Err(bad(
                "estimator.method",
                format!(
                    "must be thesis, lights or moire, got `{}`",
                    self.estimator.method
                ),
            ));
        }
        if !(self.monitor.report_period_s.is_finite() && self.monitor.report_period_s > 0.0) {
            return Err(bad(
                "monitor.report_period_s",
                format!("must be > 0, got {}", self.monitor.report_period_s),
            ));
        }
        if self.realtime.priority > 99 {
            return Err(bad(
                "realtime.priority",
                format!("must be 0..=99, got {}", self.realtime.priority),
            ));
        }
        self.bridge.check().map_err(|(key, why)| bad(key, why))?;
        self.controller
            .check()
            .map_err(|(key, why)| bad(key, why))?;
        self.vehicle.check().map_err(|(key, why)| bad(key, why))?;
        if self.vehicle.enabled {
            let follows = matches!(
                self.source,
                SourceConfig::Synth {
                    follow_vehicle: true,
                    ..
                }
            );
            if !follows {
                return Err(bad(
                    "vehicle.enabled",
                    "needs the synthetic camera to follow it ([source] kind = \"synth\", follow_vehicle = true)".into(),
                ));
            }
            let plan = self.controller.law.plan.surface_height;
            let world = self.vehicle.world.carrier.surface_height_m;
            if self.controller.enabled && (plan - world).abs() > 1e-9 {
                return Err(bad(
                    "controller.law.plan.surface_height",
                    format!("({plan} m) differs from vehicle.world.carrier.surface_height_m ({world} m): the controller would land on a surface that is not there"),
                ));
            }
        }
        let sup = &self.supervisor;
        if sup.restart_backoff_ms == 0 || sup.restart_backoff_ms > sup.restart_backoff_max_ms {
            return Err(bad(
                "supervisor.restart_backoff_ms",
                format!(
                    "must be 1..=restart_backoff_max_ms ({}), got {}",
                    sup.restart_backoff_max_ms, sup.restart_backoff_ms
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
