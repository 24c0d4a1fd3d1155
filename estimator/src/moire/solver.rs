//! [`MoireSolver`]: the per-frame sequence of the `moire` method and its state.
//!
//! Per frame: coarse windows against the seed pose (the lights' pose, or the reference
//! on a seeded acquisition) -> fit lights + coarse -> fine windows against that pose ->
//! fit lights + coarse + fine (optionally: demodulate every strip again at the refined
//! pose and fit once more; measured on the samples it changes nothing above 0.02 mm
//! and doubles the pixel work, so it is off by default) -> integer and quality checks. The integers are derived afresh on every
//! frame, so a re-acquisition after a blackout is no special path: the first fix after
//! frames without one is flagged `reacquired`, and later frames whose phases moved
//! less than pi since the previous fix (so frame-to-frame unwrapping agrees with the
//! ladder) are `Tracked`.

use super::demod::{demodulate, DemodSettings, WindowPhase};
use super::fit::{attitude_sigma, FitResult, LensFreedom, LightObs, Problem};
use super::integers::check_strip;
use super::model::StripModel;
use super::rays::RayTable;
use crate::camera::Camera;
use crate::estimate::{Estimate, Fix, IntegerSource, Reason, Uncertainty};
use crate::observation::Observation;
use crate::pose::Pose;
use crate::target::{Pitch, Target};
use nalgebra::Vector3;

/// Thresholds and options of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoireConfig {
    /// Strip margin while the pose is still the seed's, m (covers its error).
    pub seed_margin: f64,
    /// Strip margin once refined, m, on top of 0.75 of a block's footprint.
    pub margin: f64,
    /// Floor of the light centroid noise, px.
    pub light_sigma_floor_px: f64,
    /// Floor of a window's phase noise, rad.
    pub phase_sigma_floor: f64,
    /// Demodulate every strip once more at the refined pose before the final fit.
    pub redemodulate: bool,
    /// Fit the raw rulings as nuisance terms in every window (see `DemodSettings`).
    pub fit_rulings: bool,
    /// Lens learning: a lens-free fit after each good frame (with this weak prior)
    /// accumulates evidence on the camera file; `free = false` disables it.
    pub lens: LensFreedom,
    /// Accumulated evidence (chi-square, 4 dof) against the lens in use above which the
    /// learnt lens replaces it.
    pub lens_adopt_chi2: f64,
    /// Largest fine-strip mean residual against the lights + coarse prediction, rad.
    pub fine_limit: f64,
    /// Largest coarse-strip mean residual against the seed's prediction, rad.
    pub coarse_limit: f64,
    /// Largest RMS light reprojection error of the final fit, px.
    pub max_lights_rms_px: f64,
    /// Largest mean squared normalised residual of a strip in the final fit.
    pub max_strip_chi2: f64,
    /// Largest one-sigma position (m) and roll/pitch, yaw (rad) given as a fix.
    pub max_sigma_position: f64,
    pub max_sigma_tilt: f64,
    pub max_sigma_yaw: f64,
    /// Frames further apart than this are not tracked, ns.
    pub track_gap_ns: u64,
}

impl Default for MoireConfig {
    fn default() -> Self {
        MoireConfig {
            seed_margin: 0.004,
            margin: 0.001,
            light_sigma_floor_px: 0.03,
            phase_sigma_floor: 0.005,
            lens: LensFreedom {
                free: true,
                sigma_focal: 0.02,
                sigma_centre_px: 8.0,
                sigma_k1: 0.01,
            },
            lens_adopt_chi2: 30.0,
            redemodulate: false,
            fit_rulings: false,
            fine_limit: 2.0,
            coarse_limit: 1.2,
            max_lights_rms_px: 1.0,
            max_strip_chi2: 16.0,
            max_sigma_position: 0.25e-3,
            max_sigma_tilt: 0.015f64.to_radians(),
            max_sigma_yaw: 0.025f64.to_radians(),
            track_gap_ns: 250_000_000,
        }
    }
}

/// Evidence on the lens accumulated over frames (information form, offsets from the
/// camera file: relative focal, principal point u, v in px, k1).
#[derive(Debug, Clone, Copy, Default)]
struct LensLearner {
    information: nalgebra::Matrix4<f64>,
    eta: nalgebra::Vector4<f64>,
    frames: usize,
    /// Sum of each frame's estimate's squared norm in its own information metric.
    sum_sq: f64,
    /// Offsets of the lens in use.
    in_use: nalgebra::Vector4<f64>,
}

/// What the last successful frame left for the next one.
#[derive(Debug, Clone, Copy)]
struct Track {
    t_ns: u64,
    /// Fine phase of each strip along the optical axis (unwrapped), rad.
    axis_phase: [f64; 4],
}

/// The last frame's measurements, for diagnostics, calibration studies and tests.
#[derive(Debug, Clone, Default)]
pub struct FrameReport {
    pub windows: Vec<WindowPhase>,
    pub fit: Option<FitResult>,
}

/// The exact joint fit of lights and fringes (see the module docs).
pub struct MoireSolver {
    /// The camera file's camera (the ray table's).
    camera: Camera,
    /// The lens in use: the file's, until enough evidence says otherwise.
    working: Camera,
    learner: LensLearner,
    target: Target,
    strips: Vec<StripModel>,
    table: RayTable,
    config: MoireConfig,
    track: Option<Track>,
    /// True when the previous frame gave no fix (or there was none yet).
    lost: bool,
    report: FrameReport,
    /// Frames that reached the final fit (paces lens learning).
    frames_seen: u64,
}

impl MoireSolver {
    pub fn new(camera: Camera, target: Target) -> Self {
        Self::with_config(camera, target, MoireConfig::default())
    }

    pub fn with_config(camera: Camera, target: Target, config: MoireConfig) -> Self {
        let strips = StripModel::of_target(&target);
        let table = RayTable::for_strips(&camera, &strips);
        MoireSolver {
            working: camera.clone(),
            learner: LensLearner::default(),
            camera,
            target,
            strips,
            table,
            config,
            track: None,
            lost: true,
            report: FrameReport::default(),
            frames_seen: 0,
        }
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    pub fn target(&self) -> &Target {
        &self.target
    }
    pub fn config(&self) -> &MoireConfig {
        &self.config
    }
    /// The measurements of the last solved frame.
    pub fn report(&self) -> &FrameReport {
        &self.report
    }

    /// The light stage found no target: the next fix is a re-acquisition.
    pub fn lose(&mut self) {
        self.lost = true;
        self.track = None;
    }

    /// Solves one frame. `reference` seeds the integers only on (re-)acquisition.
    pub fn solve(&mut self, obs: &Observation, reference: Option<&Pose>) -> Estimate {
        self.report = FrameReport::default();
        let acquiring = self.lost || self.track.is_none();
        let result = self.solve_frame(obs, reference.filter(|_| acquiring));
        match result {
            Ok((fix, axis_phase)) => {
                let tracked = self.track.filter(|t| {
                    !self.lost
                        && obs.t_ns > t.t_ns
                        && obs.t_ns - t.t_ns <= self.config.track_gap_ns
                        && t.axis_phase
                            .iter()
                            .zip(&axis_phase)
                            .all(|(a, b)| (a - b).abs() < std::f64::consts::PI)
                });
                let integers = match (fix.integers, tracked) {
                    (IntegerSource::Reference, _) => IntegerSource::Reference,
                    (_, Some(_)) => IntegerSource::Tracked,
                    _ => IntegerSource::SelfSeeded,
                };
                let fix = Fix {
                    integers,
                    reacquired: acquiring,
                    ..fix
                };
                self.track = Some(Track {
                    t_ns: obs.t_ns,
                    axis_phase,
                });
                self.lost = false;
                Ok(fix)
            }
            Err(reason) => {
                self.lost = true;
                Err(reason)
            }
        }
    }

    fn demod_all(
        &self,
        obs: &Observation,
        pose: &Pose,
        pitch: Option<Pitch>,
        margin: f64,
    ) -> Vec<WindowPhase> {
        let settings = DemodSettings {
            margin,
            second_harmonic: true,
            rulings: self.config.fit_rulings,
        };
        let mut out = Vec::new();
        for (i, s) in self.strips.iter().enumerate() {
            if pitch.is_none_or(|p| p == s.pitch) {
                let mut ws =
                    demodulate(&obs.image, &self.table, &self.camera, pose, i, s, &settings);
                for w in &mut ws {
                    w.sigma = w.sigma.max(self.config.phase_sigma_floor);
                }
                out.extend(ws);
            }
        }
        out
    }

    /// Margin for a refined pose: the configured one plus most of a block's footprint.
    fn refined_margin(&self, pose: &Pose) -> f64 {
        let footprint = pose.position.z * self.table.block() as f64 / self.camera.focal().0;
        self.config.margin + 0.75 * footprint
    }

    fn fit(
        &self,
        lights: &[LightObs],
        windows: &[WindowPhase],
        start: &Pose,
        lens: LensFreedom,
    ) -> Result<FitResult, Reason> {
        let measured: Vec<f64> = windows.iter().map(|w| w.predicted + w.residual).collect();
        let problem = Problem {
            table_rays: self.working == self.camera,
            base_camera: &self.working,
            strips: &self.strips,
            lights,
            windows,
            measured: &measured,
            lens,
        };
        let fit = problem.solve(start, 20).ok_or(Reason::FitFailed)?;
        if !fit.pose.is_finite() || fit.pose.position.z <= 0.0 {
            return Err(Reason::FitFailed);
        }
        Ok(fit)
    }

    fn solve_frame(
        &mut self,
        obs: &Observation,
        reference: Option<&Pose>,
    ) -> Result<(Fix, [f64; 4]), Reason> {
        let cam = &self.camera;
        if obs.image.width() != cam.width() as usize || obs.image.height() != cam.height() as usize
        {
            return Err(Reason::BadFrame);
        }
        if obs.lights.iter().any(|p| !cam.contains(p, -0.5)) {
            return Err(Reason::OutOfView);
        }
        let (seed, source) = match reference {
            Some(r) if r.is_finite() && r.position.z > 0.0 => (*r, IntegerSource::Reference),
            _ => (obs.lights_pose, IntegerSource::SelfSeeded),
        };
        if !seed.is_finite() || !(seed.position.z > 0.02) {
            return Err(Reason::FitFailed);
        }
        let sigma = if obs.lights_rms_px.is_finite() {
            obs.lights_rms_px.max(self.config.light_sigma_floor_px)
        } else {
            self.config.light_sigma_floor_px
        };
        let lights: Vec<LightObs> = self
            .target
            .light_positions()
            .iter()
            .zip(&obs.lights)
            .map(|(t, px)| LightObs {
                target: Vector3::new(t.x, t.y, 0.0),
                pixel: *px,
                sigma,
            })
            .collect();
        let has_coarse = self.strips.iter().any(|s| s.pitch == Pitch::Coarse);
        // 1. Coarse integers against the seed, then lights + coarse.
        let mut pose = seed;
        let mut windows = Vec::new();
        if has_coarse {
            windows = self.demod_all(obs, &seed, Some(Pitch::Coarse), self.config.seed_margin);
            for (i, s) in self.strips.iter().enumerate() {
                if s.pitch == Pitch::Coarse {
                    check_strip(&mut windows, i, self.config.coarse_limit, 1.0)?;
                }
            }
            // Here the attitude should come from the coarse fringes and only the position
            // from the lights: loosen the lights so a lens a little off (which tilts the
            // lights' attitude by tenths of a degree) cannot push the fine prediction
            // towards a wrong integer.
            let loose: Vec<LightObs> = lights
                .iter()
                .map(|l| LightObs {
                    sigma: l.sigma.max(0.5),
                    ..*l
                })
                .collect();
            pose = self.fit(&loose, &windows, &seed, LensFreedom::FIXED)?.pose;
        }
        // 2. Fine integers against the lights + coarse pose.
        let margin = self.refined_margin(&pose);
        let mut fine = self.demod_all(obs, &pose, Some(Pitch::Fine), margin);
        for (i, s) in self.strips.iter().enumerate() {
            if s.pitch == Pitch::Fine {
                check_strip(&mut fine, i, self.config.fine_limit, 1.0)?;
            }
        }
        windows.extend(fine);
        let mut fit = self.fit(&lights, &windows, &pose, LensFreedom::FIXED)?;
        // 3. Optionally every strip again at the refined pose (its residuals are then
        // small, which removes the last second-order linearisation error).
        if self.config.redemodulate {
            pose = fit.pose;
            let margin = self.refined_margin(&pose);
            windows = self.demod_all(obs, &pose, None, margin);
            for i in 0..self.strips.len() {
                check_strip(&mut windows, i, self.config.fine_limit, 0.6)?;
            }
            fit = self.fit(&lights, &windows, &pose, LensFreedom::FIXED)?;
        }
        // The integers are settled: what this frame says about the lens is evidence,
        // whether or not the frame passes the checks with the lens in use.
        // Learning costs a lens-free fit: every frame at first, then one frame in four.
        self.frames_seen += 1;
        if self.config.lens.free && (self.learner.frames < 10 || self.frames_seen.is_multiple_of(4))
        {
            if let Ok(free) = self.fit(&lights, &windows, &fit.pose, self.config.lens) {
                self.learn_lens(&free);
            }
        }
        let checked = self.check_final(&fit, &windows, &lights);
        self.report = FrameReport {
            windows: windows.clone(),
            fit: Some(fit.clone()),
        };
        checked?;
        let uncertainty = Uncertainty {
            position: [
                fit.covariance[(0, 0)].sqrt(),
                fit.covariance[(1, 1)].sqrt(),
                fit.covariance[(2, 2)].sqrt(),
            ],
            attitude: attitude_sigma(&fit.pose, &fit.covariance),
        };
        let c = &self.config;
        if uncertainty
            .position
            .iter()
            .any(|s| !(*s <= c.max_sigma_position))
            || !(uncertainty.attitude[0] <= c.max_sigma_tilt)
            || !(uncertainty.attitude[1] <= c.max_sigma_tilt)
            || !(uncertainty.attitude[2] <= c.max_sigma_yaw)
        {
            return Err(Reason::WeakFringes);
        }
        let mut axis_phase = [0.0; 4];
        let axis = fit.pose.rotation * Vector3::z();
        for (i, s) in self.strips.iter().take(4).enumerate() {
            axis_phase[i] = s.phase(&axis).unwrap_or(0.0);
        }
        Ok((
            Fix {
                pose: fit.pose,
                uncertainty: Some(uncertainty),
                integers: source,
                reacquired: false,
            },
            axis_phase,
        ))
    }

    /// Adds a lens-free fit's lens estimate to the evidence; adopts the learnt lens when
    /// the evidence against the lens in use is overwhelming.
    fn learn_lens(&mut self, free: &FitResult) {
        let Some((offsets, cov)) = free.lens else {
            return;
        };
        let Some(info) = cov.try_inverse() else {
            return;
        };
        // Offsets relative to the file's camera.
        let from_file = self.learner.in_use + nalgebra::Vector4::from(offsets);
        self.learner.information += info;
        self.learner.eta += info * from_file;
        self.learner.sum_sq += (from_file.transpose() * info * from_file)[(0, 0)];
        self.learner.frames += 1;
        let Some(cov_acc) = self.learner.information.try_inverse() else {
            return;
        };
        let estimate = cov_acc * self.learner.eta;
        // The frames' estimates must agree with each other as their covariances say;
        // if they scatter more, the evidence is not to be trusted with every later pose.
        let scatter = self.learner.sum_sq - (estimate.transpose() * self.learner.eta)[(0, 0)];
        let consistent = scatter <= 3.0 * 4.0 * (self.learner.frames.max(2) - 1) as f64;
        let d = estimate - self.learner.in_use;
        let chi2 = (d.transpose() * self.learner.information * d)[(0, 0)];
        // Adopt only a lens that is both well determined and plausible for a camera
        // file "slightly off": a wrongly adopted lens would make every later pose wrong.
        let plausible = estimate[0].abs() < 0.05
            && estimate[1].abs() < 20.0
            && estimate[2].abs() < 20.0
            && estimate[3].abs() < 0.05;
        let determined = cov_acc[(0, 0)].sqrt() < 3e-4
            && cov_acc[(1, 1)].sqrt() < 1.5
            && cov_acc[(2, 2)].sqrt() < 1.5;
        if self.learner.frames >= 5
            && plausible
            && determined
            && consistent
            && chi2 > self.config.lens_adopt_chi2
        {
            let (fx, fy) = self.camera.focal();
            let (cu, cv) = self.camera.principal_point();
            let dist = self.camera.distortion();
            let s = 1.0 + estimate[0];
            if let Ok(cam) = self.camera.with_intrinsics(
                (fx * s, fy * s),
                (cu + estimate[1], cv + estimate[2]),
                crate::camera::Distortion {
                    k1: dist.k1 + estimate[3],
                    ..dist
                },
            ) {
                self.working = cam;
                self.learner.in_use = estimate;
            }
        }
    }

    /// The lens in use (the camera file's unless the solver learnt a better one).
    pub fn working_camera(&self) -> &Camera {
        &self.working
    }

    /// The final integer and quality checks on the joint fit.
    fn check_final(
        &self,
        fit: &FitResult,
        windows: &[WindowPhase],
        lights: &[LightObs],
    ) -> Result<(), Reason> {
        let mut sum = 0.0;
        for l in lights {
            let p = fit.pose.target_to_camera(&l.target);
            let px = fit.camera.project(&p).ok_or(Reason::FitFailed)?;
            sum += (px - l.pixel).norm_squared();
        }
        let rms = (sum / lights.len().max(1) as f64).sqrt();
        if !(rms <= self.config.max_lights_rms_px) {
            return Err(Reason::IntegerConflict);
        }
        let phase_res = &fit.residuals[2 * lights.len()..];
        for (i, s) in self.strips.iter().enumerate() {
            let res: Vec<f64> = windows
                .iter()
                .zip(phase_res)
                .filter(|(w, _)| w.strip == i)
                .map(|(_, r)| *r)
                .collect();
            let needed = if s.pitch == Pitch::Fine { 2 } else { 1 };
            if res.len() < needed {
                return Err(Reason::WeakFringes);
            }
            let chi2 = res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64;
            if !(chi2 <= self.config.max_strip_chi2) {
                return Err(Reason::IntegerConflict);
            }
        }
        Ok(())
    }
}
