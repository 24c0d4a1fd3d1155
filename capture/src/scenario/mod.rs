//! Scenarios: a TOML file that says how the camera moves, which faults the frames
//! carry, at what rate, with which seed. The same file and seed always give the same
//! poses, fault kinds and pixels.
//!
//! ```toml
//! name = "hover"
//! rate = 20.0            # frames per second (default 20)
//! frames = 400           # length of a recording (default: the grid's size, or 200)
//! seed = 1
//! # camera = "cam.yaml"  # optional, relative to this file (default: the eye camera)
//! # target = "t.toml"    # optional (default: the thesis target)
//!
//! [render]               # optional; the defaults match the reference renders
//! supersampling = 4      # also blur_sigma, noise_sigma, noise_correlation, gamma
//!
//! [shutter]              # optional; the camera's timing, s (default 0, 0: global)
//! readout = 0.030        # first to last row (rolling shutter), 0 ..= 0.2
//! exposure = 0.004       # each row's exposure (motion blur), 0 ..= 0.2
//!
//! [motion]
//! kind = "hover"         # hover | wander | descent | approach | grid
//! centre = [0.1075, 0.1397, 0.6]
//!
//! [faults]               # optional per-frame rates
//! snow = 0.02
//! blackout_rate = 0.005
//! blackout_frames = [3, 10]
//!
//! [exposure]             # optional; auto-exposure steps, flicker, dimming
//! auto_step = 0.4        # see [`exposure`] for every key
//! ```
//!
//! Unknown keys and bad values are errors that name the key.
//!
//! With a shutter other than global, a frame is rendered from the motion within it
//! ([`Scenario::pose_at`]): rows at their own times, blurred over the exposure. The
//! truth of a frame stays the pose at its time, that of the middle row.
//!
//! Modules: [`motion`] (trajectories), [`approach`] (the fast weaving approach), [`schedule`] (fault kinds per frame),
//! [`exposure`] (brightness per frame and row).

pub mod approach;
pub mod exposure;
pub mod motion;
pub mod schedule;

pub use exposure::ExposureSpec;
pub use motion::{Motion, MotionSpec};
pub use schedule::{FaultRates, FaultSchedule};

use crate::render::{FrameKind, RenderError, RenderSettings, Shutter};
use estimator::camera::CameraError;
use estimator::target::TargetError;
use estimator::{Camera, Pose, Target};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("scenario: {0}")]
    Parse(String),
    #[error("scenario: `{key}` {problem}")]
    Bad { key: String, problem: String },
    #[error("scenario camera: {0}")]
    Camera(#[from] CameraError),
    #[error("scenario target: {0}")]
    Target(#[from] TargetError),
}

impl From<(String, String)> for ScenarioError {
    fn from((key, problem): (String, String)) -> Self {
        ScenarioError::Bad { key, problem }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: Option<String>,
    rate: Option<f64>,
    frames: Option<u64>,
    #[serde(default)]
    seed: u64,
    camera: Option<PathBuf>,
    target: Option<PathBuf>,
    #[serde(default)]
    render: RenderTable,
    #[serde(default)]
    shutter: ShutterTable,
    motion: MotionSpec,
    #[serde(default)]
    faults: FaultRates,
    #[serde(default)]
    exposure: ExposureSpec,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderTable {
    supersampling: Option<usize>,
    blur_sigma: Option<f64>,
    noise_sigma: Option<f64>,
    noise_correlation: Option<f64>,
    gamma: Option<f64>,
}

/// The camera's shutter timing, s.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShutterTable {
    readout: Option<f64>,
    exposure: Option<f64>,
}

/// A loaded, validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    /// Frames per second.
    pub rate: f64,
    pub frames: u64,
    pub seed: u64,
    pub camera: Camera,
    pub target: Target,
    pub render: RenderSettings,
    /// The camera's readout and exposure ([`Shutter::GLOBAL`] unless set).
    pub shutter: Shutter,
    pub motion: Motion,
    pub faults: FaultRates,
    /// Auto-exposure, flicker and dimming; `None` when the table is absent or
    /// changes nothing (the frames are then rendered exactly as without it).
    pub exposure: Option<ExposureSpec>,
}

/// Default frame rate, frames per second (the thesis's camera).
pub const DEFAULT_RATE: f64 = 20.0;

impl Scenario {
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let default_name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        let mut s = Scenario::from_toml_str(&text, base)?;
        if s.name.is_empty() {
            s.name = default_name.unwrap_or_default();
        }
        Ok(s)
    }

    /// Parses a scenario; relative camera/target paths are taken from `base`.
    pub fn from_toml_str(text: &str, base: &Path) -> Result<Scenario, ScenarioError> {
        let f: File = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        let camera = match &f.camera {
            Some(p) => Camera::load(base.join(p))?,
            None => Camera::default_eyecam(),
        };
        let target = match &f.target {
            Some(p) => Target::load(base.join(p))?,
            None => Target::default_thesis(),
        };
        let rate = f.rate.unwrap_or(DEFAULT_RATE);
        if !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0) {
            return Err(bad(
                "rate",
                format!("must be 0 to 10000 frames/s, got {rate}"),
            ));
        }
        let d = RenderSettings::default();
        let render = RenderSettings {
            supersampling: f.render.supersampling.unwrap_or(d.supersampling),
            blur_sigma: f.render.blur_sigma.unwrap_or(d.blur_sigma),
            noise_sigma: f.render.noise_sigma.unwrap_or(d.noise_sigma),
            noise_correlation: f.render.noise_correlation.unwrap_or(d.noise_correlation),
            gamma: f.render.gamma.unwrap_or(d.gamma),
            look: d.look,
        };
        render.validate().map_err(|e| match e {
            RenderError::Settings { key, problem } => bad(&format!("render.{key}"), problem),
            other => bad("render", other.to_string()),
        })?;
        let shutter = Shutter::new(
            f.shutter.readout.unwrap_or(0.0),
            f.shutter.exposure.unwrap_or(0.0),
        )
        .map_err(|e| match e {
            RenderError::Shutter { key, problem } => bad(&format!("shutter.{key}"), problem),
            other => bad("shutter", other.to_string()),
        })?;
        f.faults.validate()?;
        f.exposure.validate()?;
        let motion = Motion::new(f.motion, f.seed, &camera, &target)?;
        let frames = f.frames.or(motion.frames()).unwrap_or(200);
        if frames == 0 || frames > 100_000_000 {
            return Err(bad("frames", format!("must be 1 to 1e8, got {frames}")));
        }
        Ok(Scenario {
            name: f.name.unwrap_or_default(),
            rate,
            frames,
            seed: f.seed,
            camera,
            target,
            render,
            shutter,
            motion,
            faults: f.faults,
            exposure: (!f.exposure.is_identity()).then_some(f.exposure),
        })
    }

    /// The same scenario with another seed (poses, faults and noise all change).
    pub fn with_seed(self, seed: u64) -> Result<Scenario, ScenarioError> {
        let motion = Motion::new(self.motion.spec().clone(), seed, &self.camera, &self.target)?;
        Ok(Scenario {
            seed,
            motion,
            ..self
        })
    }

    /// Timestamp of a frame, ns from the first.
    pub fn t_ns(&self, frame: u64) -> u64 {
        (frame as f64 * 1e9 / self.rate).round() as u64
    }

    /// The true camera pose of a frame (at its time: the middle row's).
    pub fn pose(&self, frame: u64) -> Pose {
        self.pose_at(frame, 0.0)
    }

    /// The true camera pose `offset_s` seconds from a frame's time: where the camera
    /// is while a row of a rolling-shutter frame, or part of an exposure, is taken.
    /// A grid's poses are still (the same at every offset).
    pub fn pose_at(&self, frame: u64, offset_s: f64) -> Pose {
        self.motion
            .pose(frame, self.t_ns(frame) as f64 * 1e-9 + offset_s)
    }

    /// How many of the scenario's frames carry each kind ([`FrameKind::ALL`] order).
    pub fn kind_counts(&self) -> [u64; 5] {
        let mut schedule = self.schedule();
        let mut counts = [0u64; 5];
        for _ in 0..self.frames {
            let k = schedule.next_kind();
            counts[FrameKind::ALL.iter().position(|x| *x == k).unwrap_or(0)] += 1;
        }
        counts
    }

    /// Lowest and highest camera height over the scenario's frames, m.
    pub fn height_range(&self) -> (f64, f64) {
        (0..self.frames)
            .map(|f| self.pose(f).position.z)
            .fold((f64::MAX, f64::MIN), |(a, b), z| (a.min(z), b.max(z)))
    }

    /// The fault kinds of this scenario's frames, in order.
    pub fn schedule(&self) -> FaultSchedule {
        FaultSchedule::new(self.faults.clone(), self.seed)
    }
}

fn bad(key: &str, problem: String) -> ScenarioError {
    ScenarioError::Bad {
        key: key.to_string(),
        problem,
    }
}
