//! What the solver knows of its lens across frames: the lens in use (the camera file's
//! until the frames say otherwise), how far it is trusted, and the evidence of past
//! frames, kept in information form with a finite memory.
//!
//! Why: one view from 0.8 m pins the focal length to about 0.1 % (the fringe gradient
//! over a strip a hundred pixels long), which is a millimetre of height; a file a
//! percent off is 8 mm. So a single frame can tell that a file is wrong, but not by how
//! much to better than the bars need; a few dozen frames can. Each frame's evidence
//! (the lens information with the pose marginalised out, [`LensEvidence`]) is added
//! here; the frame test ([`LensBelief::contradiction`]) says whether this frame alone
//! contradicts the lens in use by more than noise, in which case the frame's pose must
//! come from a fit that frees the lens under everything learnt so far
//! ([`LensBelief::free_prior`]); and once the learnt lens is decisively better and
//! well determined it becomes the lens in use ([`LensBelief::update`]).

use super::fit::{LensEvidence, Problem};
use super::lens::{with_offsets, LensPrior, LensSigma};
use crate::camera::Camera;
use crate::pose::Pose;
use nalgebra::{Matrix4, Vector4};

/// How the lens is trusted and learnt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LensConfig {
    /// How well the camera file is trusted while the frames agree with it (enters
    /// every published uncertainty until a learnt lens replaces the file's).
    pub file: LensSigma,
    /// How far off a camera file may plausibly be: the prior of the lens-free fits.
    pub tolerance: LensSigma,
    /// A frame contradicts the lens in use when freeing the lens (within `tolerance`)
    /// lowers its chi-square by more than this (4 degrees of freedom).
    pub frame_chi2: f64,
    /// The learnt lens replaces the one in use when they differ by more than this
    /// chi-square (4 dof) in the learnt lens's own metric.
    pub adopt_chi2: f64,
    /// Memory of the evidence, frames (older frames fade out, so a lens that drifts
    /// with temperature or refocusing is followed and model errors cannot pile up
    /// into false certainty).
    pub memory_frames: f64,
    /// Learn at all (off: the file is held, and frames contradicting it are refused).
    pub learn: bool,
}

impl Default for LensConfig {
    fn default() -> Self {
        LensConfig {
            // The file is taken as exact while the frames agree with it: the frame
            // test catches a file off by more than one frame's noise, the learnt lens
            // smaller errors over frames. A known calibration tolerance goes here.
            file: LensSigma {
                focal: 0.0,
                centre_px: 0.0,
                k1: 0.0,
            },
            tolerance: LensSigma {
                focal: 0.02,
                centre_px: 8.0,
                k1: 0.01,
            },
            frame_chi2: 25.0,
            adopt_chi2: 25.0,
            memory_frames: 400.0,
            learn: true,
        }
    }
}

/// The lens in use and the evidence on it (offsets from the camera file).
#[derive(Debug, Clone)]
pub struct LensBelief {
    file: Camera,
    working: Camera,
    config: LensConfig,
    in_use: Vector4<f64>,
    in_use_cov: Matrix4<f64>,
    info: Matrix4<f64>,
    eta: Vector4<f64>,
    /// Sum of each frame's own estimate's squared norm in its metric (for the scatter).
    sum_sq: f64,
    /// Effective number of frames in memory.
    weight: f64,
    /// True once the frames replaced the file's lens by the learnt one.
    adopted: bool,
    /// Poses whose evidence counted in full (see [`LensBelief::novelty`]).
    anchors: Vec<Pose>,
}

/// Most anchor poses remembered.
const MAX_ANCHORS: usize = 64;
/// Pose change after which a frame's model errors are its own: the strips move by a
/// third of a fringe period in the image, or the fringes by half a period.
const NOVEL_POSITION: f64 = 0.01;
const NOVEL_ANGLE: f64 = 0.0175;

impl LensBelief {
    pub fn new(file: Camera, config: LensConfig) -> LensBelief {
        LensBelief {
            working: file.clone(),
            file,
            in_use: Vector4::zeros(),
            in_use_cov: config.file.covariance(),
            config,
            info: Matrix4::zeros(),
            eta: Vector4::zeros(),
            sum_sq: 0.0,
            weight: 0.0,
            adopted: false,
            anchors: Vec::new(),
        }
    }

    /// The lens in use.
    pub fn working(&self) -> &Camera {
        &self.working
    }
    /// Covariance of the lens in use's offsets (how far it is trusted).
    pub fn in_use_covariance(&self) -> &Matrix4<f64> {
        &self.in_use_cov
    }
    pub fn config(&self) -> &LensConfig {
        &self.config
    }
    /// True once the learnt lens replaced the camera file's.
    pub fn adopted(&self) -> bool {
        self.adopted
    }
    /// Offsets of the lens in use from the camera file.
    pub fn in_use(&self) -> Vector4<f64> {
        self.in_use
    }

    /// The best lens from the tolerance prior and the evidence in memory: offsets from
    /// the file and their covariance.
    pub fn learnt(&self) -> Option<(Vector4<f64>, Matrix4<f64>)> {
        let cov = (self.config.tolerance.information() + self.info).try_inverse()?;
        Some((cov * self.eta, cov))
    }

    /// Prior for a lens-free fit whose base camera is the lens in use.
    pub fn free_prior(&self) -> Option<LensPrior> {
        let (mean, cov) = self.learnt()?;
        Some(LensPrior {
            mean: mean - self.in_use,
            information: cov.try_inverse()?,
        })
    }

    /// The chi-square a frame's evidence gains when the lens may move within the
    /// tolerance about the lens in use, in units of the frame's residual `scale`.
    pub fn contradiction(&self, ev: &LensEvidence, scale: f64) -> f64 {
        let a = ev.information + self.config.tolerance.information();
        match a.cholesky() {
            Some(c) => ev.gradient.dot(&c.solve(&ev.gradient)) / scale.max(1e-12),
            None => f64::INFINITY,
        }
    }

    /// The frame's residual scale (its lens-free chi-square per degree of freedom, at
    /// least 1): evidence from a frame noisier than its windows claim counts less.
    pub fn scale(&self, ev: &LensEvidence) -> f64 {
        let a = ev.information + self.config.tolerance.information();
        let gain = a
            .cholesky()
            .map_or(0.0, |c| ev.gradient.dot(&c.solve(&ev.gradient)));
        ((ev.chi2 - gain).max(0.0) / ev.dof as f64).max(1.0)
    }

    /// How much of a frame at `pose` is new evidence, 0 to 1. Frames from (nearly) the
    /// same pose share their model errors (the windows sit on the same fringes, the
    /// same pixels): a hover of a hundred frames is a few independent views, not a
    /// hundred, and counting it as a hundred would make the learnt lens falsely sure.
    pub fn novelty(&self, pose: &Pose) -> f64 {
        self.anchors
            .iter()
            .map(|a| {
                let dp = (a.position - pose.position).norm() / NOVEL_POSITION;
                let da = a.angle_to(pose) / NOVEL_ANGLE;
                (dp * dp + da * da).sqrt()
            })
            .fold(1.0, f64::min)
    }

    /// Adds one frame's evidence (linearised at the lens in use) taken at `pose`.
    pub fn add(&mut self, ev: &LensEvidence, scale: f64, pose: &Pose) {
        if !self.config.learn || !ev.information.iter().all(|v| v.is_finite()) {
            return;
        }
        let novelty = self.novelty(pose);
        if novelty >= 1.0 {
            if self.anchors.len() == MAX_ANCHORS {
                self.anchors.remove(0);
            }
            self.anchors.push(*pose);
        }
        let keep = 1.0 - 1.0 / self.config.memory_frames.max(1.0);
        let info = ev.information * (novelty / scale);
        let b = ev.gradient * (novelty / scale);
        let eta = info * self.in_use - b;
        // The frame's own estimate x = in_use - I^-1 b, its squared norm x^T I x.
        let reg = info + self.config.tolerance.information() * 1e-3;
        let own = reg.cholesky().map_or(0.0, |c| {
            let x = self.in_use - c.solve(&b);
            x.dot(&(info * x))
        });
        self.info = self.info * keep + info;
        self.eta = self.eta * keep + eta;
        self.sum_sq = self.sum_sq * keep + own;
        self.weight = self.weight * keep + novelty;
    }

    /// Adopts the learnt lens when it is decisively better than the camera file, well
    /// determined, plausible and consistent over frames; once adopted, the lens in use
    /// follows the learnt one every frame. True when the lens in use changed.
    pub fn update(&mut self) -> bool {
        if !self.config.learn || self.weight < 5.0 {
            return false;
        }
        let Some((mean, cov)) = self.learnt() else {
            return false;
        };
        let Some(info) = cov.try_inverse() else {
            return false;
        };
        // The frames must agree with each other as their covariances say; if they
        // scatter more, the evidence is not to be trusted with every later pose.
        let scatter = self.sum_sq - mean.dot(&self.eta);
        let consistent = scatter <= 3.0 * 4.0 * (self.weight - 1.0).max(1.0);
        let t = &self.config.tolerance;
        let plausible = mean[0].abs() < 2.5 * t.focal
            && mean[1].abs() < 2.5 * t.centre_px
            && mean[2].abs() < 2.5 * t.centre_px
            && mean[3].abs() < 2.5 * t.k1;
        let determined =
            cov[(0, 0)].sqrt() < 3e-4 && cov[(1, 1)].sqrt() < 1.5 && cov[(2, 2)].sqrt() < 1.5;
        if !(consistent && plausible && determined) {
            return false;
        }
        if !self.adopted {
            // Against the file: only a decisive difference replaces it.
            let d = mean - self.in_use;
            if !(d.dot(&(info * d)) > self.config.adopt_chi2) {
                return false;
            }
            self.adopted = true;
        }
        match with_offsets(&self.file, &mean) {
            Some(cam) => {
                self.working = cam;
                self.in_use = mean;
                self.in_use_cov = cov;
                true
            }
            None => false,
        }
    }
}

/// The lens evidence of a fit problem at a pose, and the frame's residual scale.
pub fn evidence(
    problem: &Problem,
    belief: &LensBelief,
    pose: &Pose,
) -> Option<(LensEvidence, f64)> {
    let ev = problem.lens_evidence(pose)?;
    let scale = belief.scale(&ev);
    Some((ev, scale))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6x4, Vector3};

    /// Evidence a frame would give on a lens at `offsets` from the file, with the
    /// given one-sigma per offset, linearised at the lens in use.
    fn evidence_for(belief: &LensBelief, offsets: Vector4<f64>, sigma: [f64; 4]) -> LensEvidence {
        let info = Matrix4::from_diagonal(&Vector4::from_fn(|i, _| 1.0 / (sigma[i] * sigma[i])));
        LensEvidence {
            information: info,
            gradient: -(info * (offsets - belief.in_use())),
            sensitivity: Matrix6x4::zeros(),
            chi2: 40.0,
            dof: 40,
        }
    }

    fn pose(k: usize) -> Pose {
        Pose::from_rpy(
            Vector3::new(0.1 + 0.02 * k as f64, 0.14, 0.45),
            0.02 * k as f64,
            0.0,
            0.0,
        )
    }

    #[test]
    fn a_file_a_percent_off_is_learnt_from_a_few_views_and_a_right_one_kept() {
        let offsets = Vector4::new(-0.0099, -3.5, 2.4, 0.0028);
        let sigma = [5e-4, 0.7, 0.7, 1e-3];
        let mut belief = LensBelief::new(Camera::default_eyecam(), LensConfig::default());
        let ev = evidence_for(&belief, offsets, sigma);
        // One frame alone already contradicts the file.
        assert!(belief.contradiction(&ev, 1.0) > LensConfig::default().frame_chi2);
        let mut adopted_at = None;
        for k in 0..12 {
            let ev = evidence_for(&belief, offsets, sigma);
            belief.add(&ev, 1.0, &pose(k));
            if belief.update() && adopted_at.is_none() {
                adopted_at = Some(k);
            }
        }
        assert!(adopted_at.is_some_and(|k| k < 8), "{adopted_at:?}");
        let d = belief.in_use() - offsets;
        assert!(
            d[0].abs() < 2e-4 && d[1].abs() < 0.3 && d[2].abs() < 0.3,
            "{d}"
        );
        let (fx, _) = belief.working().focal();
        assert!((fx - 525.0 * (1.0 - 0.0099)).abs() < 0.1, "{fx}");
        // The same evidence from one pose over and over is one view, not twelve.
        let mut hover = LensBelief::new(Camera::default_eyecam(), LensConfig::default());
        for _ in 0..12 {
            let ev = evidence_for(&hover, offsets, sigma);
            hover.add(&ev, 1.0, &pose(0));
            hover.update();
        }
        assert!(!hover.adopted());
        // A file the frames agree with stays the lens in use.
        let mut right = LensBelief::new(Camera::default_eyecam(), LensConfig::default());
        for k in 0..12 {
            let ev = evidence_for(&right, Vector4::zeros(), sigma);
            assert!(right.contradiction(&ev, 1.0) < 1e-9);
            right.add(&ev, 1.0, &pose(k));
            assert!(!right.update());
        }
        assert_eq!(right.working(), &Camera::default_eyecam());
    }
}
