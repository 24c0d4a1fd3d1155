//! The camera and the estimator as one sensor: a true camera pose in, a rendered frame
//! (with the scenario's faults and noise) estimated into a pose or a refusal out. The
//! same `capture::synth` renderer and `estimator::Estimator` the real-time processes
//! run, so a lock-stepped flight measures what the process set would see.

use capture::render::FrameKind;
use capture::scenario::{Scenario, ScenarioError};
use capture::synth::{SynthError, SynthSource};
use estimator::score::{target_in_view, IN_VIEW_MARGIN_PX};
use estimator::{Estimate, Estimator, EstimatorOptions, Method, Pose, RgbImage};
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum VisionError {
    #[error("synthetic camera scenario: {0}")]
    Scenario(#[from] ScenarioError),
    #[error("synthetic camera: {0}")]
    Synth(#[from] SynthError),
    #[error("frame buffer: {0}")]
    Image(#[from] estimator::image::ImageError),
}

/// What the camera delivered for a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameSource {
    /// Rendered, carrying the scenario's fault kind (`Good` for a clean frame).
    Rendered(FrameKind),
    /// A black frame of an injected outage (not rendered).
    Blackout,
    /// The renderer refused the pose (camera below the target top: after a crash).
    Unrenderable,
}

impl FrameSource {
    pub fn name(self) -> &'static str {
        match self {
            FrameSource::Rendered(k) => k.name(),
            FrameSource::Blackout => "blackout",
            FrameSource::Unrenderable => "unrenderable",
        }
    }

    /// Whether the picture was meant to show the target clean.
    pub fn is_good(self) -> bool {
        self == FrameSource::Rendered(FrameKind::Good)
    }
}

/// One frame through the sensor.
#[derive(Debug, Clone, Copy)]
pub struct Sighting {
    pub source: FrameSource,
    pub estimate: Estimate,
    /// Wall-clock time of the estimate alone, ns (rendering excluded).
    pub estimate_ns: u64,
    /// Every light and strip of the target inside the image (from the truth pose).
    pub in_view: bool,
}

/// The fault rates of capture/scenarios/faults8.toml: about 8 % faulted frames
/// (snow, tint, red clutter, single black frames) and blackouts of 3 to 10 frames.
const FAULTS8: &str = "[faults]\nsnow = 0.02\ntint = 0.02\nredblob = 0.02\nblack = 0.006\n\
blackout_rate = 0.004\nblackout_frames = [3, 10]\n";

/// The synthetic scenario behind the camera: only its rate, seed, render settings and
/// fault schedule matter; the motion is ignored because every pose is given.
pub fn camera_scenario(rate_hz: f64, seed: u64, faults: bool) -> Result<Scenario, ScenarioError> {
    let text = format!(
        "name = \"flight\"\nrate = {rate_hz:?}\nframes = 100000000\nseed = {seed}\n\
[motion]\nkind = \"hover\"\ncentre = [0.1075, 0.1397, 0.6]\n{}",
        if faults { FAULTS8 } else { "" }
    );
    Scenario::from_toml_str(&text, std::path::Path::new("."))
}

/// See the module documentation.
pub struct Vision {
    source: SynthSource,
    estimator: Estimator,
    buffer: Vec<u8>,
}

impl Vision {
    pub fn new(scenario: Scenario) -> Result<Self, VisionError> {
        let camera = scenario.camera.clone();
        let target = scenario.target.clone();
        let source = SynthSource::new(scenario)?;
        let buffer = vec![0u8; source.frame_bytes()];
        let estimator = Estimator::new(camera, target, Method::Moire, EstimatorOptions::default());
        Ok(Self {
            source,
            estimator,
            buffer,
        })
    }

    /// The frame seen from `truth` at `t_ns`: black without rendering when
    /// `blackout`, else rendered with the schedule's fault. `reference` seeds the
    /// estimator's fringe integers, as the thesis's Vicon did (None: self-seeded).
    pub fn sight(
        &mut self,
        truth: &Pose,
        t_ns: u64,
        blackout: bool,
        reference: Option<&Pose>,
    ) -> Result<Sighting, VisionError> {
        let in_view = target_in_view(
            self.estimator.camera(),
            self.estimator.target(),
            truth,
            IN_VIEW_MARGIN_PX,
        );
        let source = if blackout {
            self.buffer.fill(0);
            FrameSource::Blackout
        } else {
            match self.source.next_frame_at(truth, &mut self.buffer) {
                Ok(info) => FrameSource::Rendered(info.kind),
                Err(SynthError::Render(_)) => {
                    self.buffer.fill(0);
                    FrameSource::Unrenderable
                }
                Err(e) => return Err(e.into()),
            }
        };
        let (w, h) = (self.source.width() as usize, self.source.height() as usize);
        let image = RgbImage::new(w, h, 3 * w, &self.buffer)?;
        let started = Instant::now();
        let estimate = self.estimator.estimate(&image, t_ns, reference);
        let estimate_ns = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
        Ok(Sighting {
            source,
            estimate,
            estimate_ns,
            in_view,
        })
    }
}
