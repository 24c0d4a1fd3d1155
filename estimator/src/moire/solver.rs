//! [`MoireSolver`]: the per-frame sequence of the `moire` method and its state.
//!
//! Per frame: coarse windows against the seed pose (the lights' pose, or the reference
//! on a seeded acquisition) -> fit lights + coarse -> fine windows against that pose
//! (the rulings' folded terms the pose predicts removed; what they can still do is
//! common to a strip's windows, and the joint fit takes it as the correlated pattern
//! it is; each window's sigma also takes what the windows' amplitudes say they carry
//! besides the moire) -> fit lights + coarse + fine with the lens in use held -> the
//! lens test:
//! does this frame alone contradict the lens in use by more than its noise
//! ([`super::learn`])? If so, the pose comes from a fit that frees the lens under all
//! that was learnt of it, and its uncertainty includes the lens's -> the lights' noise
//! as that fit sees it (refit if they scatter twice what the light stage claimed) ->
//! integer, residual and uncertainty checks ([`super::quality`]) -> the frame's lens
//! evidence joins the belief. The integers are derived afresh
//! on every frame, so a re-acquisition after a blackout is no special path: the first
//! fix after frames without one is flagged `reacquired`, and later frames whose phases
//! moved less than pi since the previous fix (so frame-to-frame unwrapping agrees with
//! the ladder) are `Tracked`.

pub use super::config::MoireConfig;
use super::demod::{demodulate, DemodSettings, WindowPhase, NC};
use super::fit::{FitResult, LensEvidence, LightObs, Problem};
use super::integers::check_strip;
use super::learn::{evidence, LensBelief};
use super::lens::LensPrior;
use super::model::StripModel;
use super::quality::{check_final, gate, light_noise, LIGHT_DISAGREEMENT};
use super::rays::RayTable;
use super::scatter::widen_for_contamination;
use crate::camera::Camera;
use crate::estimate::{Estimate, Fix, IntegerSource, Reason};
use crate::motion::RowMotion;
use crate::observation::Observation;
use crate::pose::Pose;
use crate::target::{Pitch, Target};
use nalgebra::{Matrix6, Vector3};

/// The fit a frame's pose comes from, with what the lens test found.
struct Final {
    fit: FitResult,
    /// The pose of the fit with the lens in use held (`fit`'s own unless freed).
    held_pose: Pose,
    /// Pose covariance with the lens's uncertainty included.
    total: Matrix6<f64>,
    contradiction: f64,
    freed: bool,
    evidence: Option<(LensEvidence, f64)>,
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
    /// The fit the frame's pose came from (lens held, or freed by the lens test).
    pub fit: Option<FitResult>,
    /// Chi-square the frame gains by freeing the lens (the lens test's statistic).
    pub lens_contradiction: f64,
    /// True when the lens test freed the lens for this frame.
    pub lens_freed: bool,
    /// The fit passed the integer and residual checks (its pose is consistent, even
    /// if a precision gate then refused it): good enough to follow the motion by.
    pub consistent: bool,
}

/// The exact joint fit of lights and fringes (see the module docs).
pub struct MoireSolver {
    /// The camera file's camera.
    camera: Camera,
    /// The lens in use and what was learnt of it; the ray table is the working lens's.
    lens: LensBelief,
    target: Target,
    strips: Vec<StripModel>,
    table: RayTable,
    /// The lens the ray table was built for (the working lens, to within a fraction
    /// of a pixel: the table is rebuilt when the learnt lens moves further).
    table_camera: Camera,
    config: MoireConfig,
    track: Option<Track>,
    /// True when the previous frame gave no fix (or there was none yet).
    lost: bool,
    report: FrameReport,
    /// The frame's rolling-shutter motion, if it has one (for the joint fit).
    motion: Option<RowMotion>,
    /// The camera the last fix was made with.
    fix_camera: Camera,
}

impl MoireSolver {
    pub fn new(camera: Camera, target: Target) -> Self {
        Self::with_config(camera, target, MoireConfig::default())
    }

    pub fn with_config(camera: Camera, target: Target, config: MoireConfig) -> Self {
        let strips = StripModel::of_target(&target);
        let table = RayTable::for_strips(&camera, &strips);
        MoireSolver {
            lens: LensBelief::new(camera.clone(), config.lens),
            fix_camera: camera.clone(),
            table_camera: camera.clone(),
            camera,
            target,
            strips,
            table,
            config,
            track: None,
            lost: true,
            report: FrameReport::default(),
            motion: None,
        }
    }

    /// The camera file's camera.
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
    /// The lens in use (the camera file's unless the solver learnt a better one).
    pub fn working_camera(&self) -> &Camera {
        self.lens.working()
    }
    /// The lens belief (in use, trust, evidence).
    pub fn lens(&self) -> &LensBelief {
        &self.lens
    }
    /// The camera the last fix was made with: where that fix puts the lights in the
    /// image is to be checked with this lens, not the file's.
    pub fn fix_camera(&self) -> &Camera {
        &self.fix_camera
    }

    /// Forgets the last frame's measurements: a frame the pipeline refuses before the
    /// solver sees it leaves no report of an earlier frame behind.
    pub fn clear_report(&mut self) {
        self.report = FrameReport::default();
    }

    /// The light stage found no target: the next fix is a re-acquisition.
    pub fn lose(&mut self) {
        self.lost = true;
        self.track = None;
    }

    /// Solves one frame. `reference` seeds the integers only on (re-)acquisition.
    pub fn solve(&mut self, obs: &Observation, reference: Option<&Pose>) -> Estimate {
        self.report = FrameReport::default();
        self.motion = obs.motion;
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
        terms: bool,
    ) -> Vec<WindowPhase> {
        let settings = DemodSettings {
            margin,
            third_harmonic: true,
            nuisance: self.config.fit_rulings,
            terms,
            motion: obs.motion,
        };
        let cam = &self.table_camera;
        let mut out = Vec::new();
        for (i, s) in self.strips.iter().enumerate() {
            if pitch.is_none_or(|p| p == s.pitch) {
                let mut ws = demodulate(&obs.image, &self.table, cam, pose, i, s, &settings);
                let n = ws.len();
                for w in &mut ws {
                    // The window's own noise, and what the rulings' folded terms the
                    // pose predicts there can do to it (`super::alias`): in `sigma`
                    // in full (common to the strip's windows, for the checks that
                    // average them), and for the joint fit as a pattern correlated
                    // over the strip, or, without `correlated_leak`, folded into
                    // `noise` the same way.
                    let own = w.sigma.max(self.config.phase_sigma_floor);
                    let scale = self.config.leak_scale;
                    w.sigma = own.hypot(scale * w.leak * (n as f64).sqrt());
                    if self.config.correlated_leak {
                        w.noise = own;
                        w.leak_vec.iter_mut().for_each(|v| *v *= scale);
                    } else {
                        w.noise = w.sigma;
                        w.leak_vec = [0.0; NC];
                    }
                }
                widen_for_contamination(&mut ws);
                out.extend(ws);
            }
        }
        out
    }

    /// Margin for a refined pose: the configured one plus most of a block's footprint.
    fn refined_margin(&self, pose: &Pose) -> f64 {
        let f = self.lens.working().focal().0;
        let footprint = pose.position.z * self.table.block() as f64 / f;
        self.config.margin + 0.75 * footprint
    }

    fn problem<'a>(
        &'a self,
        lights: &'a [LightObs],
        windows: &'a [WindowPhase],
        measured: &'a [f64],
        lens: Option<LensPrior>,
    ) -> Problem<'a> {
        Problem {
            table_rays: self.table_camera == *self.lens.working(),
            base_camera: self.lens.working(),
            strips: &self.strips,
            lights,
            windows,
            measured,
            lens,
            rolling: self.motion,
        }
    }

    fn fit(
        &self,
        lights: &[LightObs],
        windows: &[WindowPhase],
        start: &Pose,
        lens: Option<LensPrior>,
    ) -> Result<FitResult, Reason> {
        let measured = measured(windows);
        let fit = self
            .problem(lights, windows, &measured, lens)
            .solve(start, 20)
            .ok_or(Reason::FitFailed)?;
        if !fit.pose.is_finite() || fit.pose.position.z <= 0.0 {
            return Err(Reason::FitFailed);
        }
        Ok(fit)
    }

    fn light_obs(&self, obs: &Observation) -> Vec<LightObs> {
        // The light stage's RMS residual (through the camera file), floored; checked
        // again after the joint fit, once the lens is settled (`light_noise`).
        let floor = self.config.light_sigma_floor_px;
        let sigma = if obs.lights_rms_px.is_finite() {
            obs.lights_rms_px.max(floor)
        } else {
            floor
        };
        self.target
            .light_positions()
            .iter()
            .zip(&obs.lights)
            .enumerate()
            .filter(|(k, _)| obs.cut != Some(*k))
            .map(|(_, (t, px))| LightObs {
                target: Vector3::new(t.x, t.y, 0.0),
                pixel: *px,
                sigma,
            })
            .collect()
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
        let whole = (0..5).filter(|&k| obs.cut != Some(k));
        if whole
            .map(|k| obs.lights[k])
            .any(|p| !cam.contains(&p, -0.5))
        {
            return Err(Reason::OutOfView);
        }
        let (seed, source) = match reference {
            Some(r) if r.is_finite() && r.position.z > 0.0 => (*r, IntegerSource::Reference),
            _ => (obs.lights_pose, IntegerSource::SelfSeeded),
        };
        if !seed.is_finite() || !(seed.position.z > 0.02) {
            return Err(Reason::FitFailed);
        }
        let mut lights = self.light_obs(obs);
        let has_coarse = self.strips.iter().any(|s| s.pitch == Pitch::Coarse);
        // 1. Coarse integers against the seed, then lights + coarse.
        let mut pose = seed;
        let mut windows = Vec::new();
        if has_coarse {
            windows = self.demod_all(
                obs,
                &seed,
                Some(Pitch::Coarse),
                self.config.seed_margin,
                true,
            );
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
            pose = self.fit(&loose, &windows, &seed, None)?.pose;
        }
        // 2. Fine integers against the lights + coarse pose.
        let margin = self.refined_margin(&pose);
        let mut fine = self.demod_all(obs, &pose, Some(Pitch::Fine), margin, true);
        for (i, s) in self.strips.iter().enumerate() {
            if s.pitch == Pitch::Fine {
                check_strip(&mut fine, i, self.config.fine_limit, 1.0)?;
            }
        }
        windows.extend(fine);
        // 3. The joint fit with the lens in use, and the lens test; then the lights'
        // noise from that fit's own residuals (the lens settled), refitting if the
        // lights prove noisier than the light stage's fit said.
        let mut fin = self.final_fit(&lights, &windows, &pose)?;
        let leaky = windows
            .iter()
            .any(|w| w.leak > self.config.redemodulate_leak);
        if self.config.redemodulate && leaky {
            // The rulings' terms carry the bottom ruling's order times the predicted
            // phase: demodulated against the lights + coarse pose, a tilt error there
            // bends them along the strip away from one common amplitude. Once more
            // against the joint fit's pose, whose phases are right to a few hundredths
            // (the held lens's pose when the fit freed the lens: the windows' rays are
            // the held lens's).
            let refined = fin.held_pose;
            let margin = self.refined_margin(&refined);
            let mut again = self.demod_all(obs, &refined, Some(Pitch::Fine), margin, true);
            for (i, s) in self.strips.iter().enumerate() {
                if s.pitch == Pitch::Fine {
                    check_strip(&mut again, i, self.config.fine_limit, 1.0)?;
                }
            }
            windows.retain(|w| self.strips[w.strip].pitch != Pitch::Fine);
            windows.extend(again);
            fin = self.final_fit(&lights, &windows, &refined)?;
        }
        // Lights scattering well beyond what the light stage claimed (snow on a light,
        // a blob beside one): their noise is what the joint fit shows, refit with it.
        let noise = light_noise(&fin.fit, &lights);
        if noise > LIGHT_DISAGREEMENT * lights[0].sigma {
            let noisy: Vec<LightObs> = lights
                .iter()
                .map(|l| LightObs { sigma: noise, ..*l })
                .collect();
            fin = self.final_fit(&noisy, &windows, &fin.fit.pose)?;
            lights = noisy;
        }
        let Final {
            fit,
            held_pose: _,
            total,
            contradiction,
            freed,
            evidence: lens_ev,
        } = fin;
        let checked = check_final(&self.config, &self.strips, &fit, &windows, &lights);
        self.report = FrameReport {
            windows: windows.clone(),
            fit: Some(fit.clone()),
            lens_contradiction: contradiction,
            lens_freed: freed,
            consistent: checked.is_ok(),
        };
        checked?;
        // The integers are settled and the fit is consistent: what this frame says
        // about the lens is evidence, whether or not its pose is precise enough.
        if let Some((ev, scale)) = lens_ev {
            self.lens.add(&ev, scale, &fit.pose);
            if self.lens.update() && lens_moved(&self.table_camera, self.lens.working()) {
                self.table = RayTable::for_strips(self.lens.working(), &self.strips);
                self.table_camera = self.lens.working().clone();
            }
        }
        let config = match self.motion {
            Some(_) => MoireConfig {
                max_sigma_tilt: self.config.max_sigma_tilt_moving,
                ..self.config
            },
            None => self.config,
        };
        let uncertainty = gate(&config, &fit, &total)?;
        // A rate the frame moved far beyond its prior says the prior was wrong, and the
        // middle row's pose, extrapolated with it, cannot be trusted to its sigma.
        if let (Some(m), Some(rate)) = (self.motion, fit.rate) {
            let dv = (rate.velocity - m.rate.velocity).norm() / m.sigma_velocity;
            let dw = (rate.omega - m.rate.omega).norm() / m.sigma_omega;
            if dv.max(dw) > self.config.max_rate_correction {
                return Err(Reason::WeakFringes);
            }
        }
        // One frame contradicting the camera file barely is no proof that the file is
        // off (a ruling term the model misses can mimic a lens error). Until the belief
        // has adopted a lens of its own, a frame that freed the lens on a contradiction
        // short of decisive is given only when its roll and pitch, the lens's share
        // included, are as tight as a held frame's.
        let tight = uncertainty.attitude[..2]
            .iter()
            .all(|s| *s <= self.config.max_sigma_tilt);
        let decisive = contradiction >= self.config.decisive_lens_chi2;
        if freed && !self.lens.adopted() && !tight && !decisive {
            return Err(Reason::WeakFringes);
        }
        self.fix_camera = fit.camera.clone();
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

    /// The joint fit with the lens in use held, the lens test, and, when this frame
    /// contradicts the lens in use, the fit that frees it under what is known of it.
    fn final_fit(
        &self,
        lights: &[LightObs],
        windows: &[WindowPhase],
        start: &Pose,
    ) -> Result<Final, Reason> {
        let held = self.fit(lights, windows, start, None)?;
        let held_pose = held.pose;
        let meas = measured(windows);
        let evidence = evidence(
            &self.problem(lights, windows, &meas, None),
            &self.lens,
            &held.pose,
        );
        let contradiction =
            evidence.map_or(f64::INFINITY, |(ev, s)| self.lens.contradiction(&ev, s));
        // A frame taken while moving through a rolling shutter neither frees nor teaches
        // the lens: what its rate misses would pass for a lens error.
        let moving = self.motion.is_some();
        let freed = !moving && !(contradiction <= self.config.lens.frame_chi2);
        let (fit, total) = if freed {
            // This frame says the lens in use is off: its pose must come from a fit
            // that frees the lens under what is known of it, uncertainty included.
            if !self.config.lens.learn {
                return Err(Reason::IntegerConflict);
            }
            let prior = self.lens.free_prior().ok_or(Reason::FitFailed)?;
            let free = self.fit(lights, windows, &held.pose, Some(prior))?;
            let total = free.covariance;
            (free, total)
        } else {
            // The lens in use agrees with the frame: its pose, with the lens's trust
            // carried into the uncertainty.
            let g = evidence.map(|(ev, _)| ev.sensitivity).unwrap_or_default();
            let total = held.covariance + g * self.lens.in_use_covariance() * g.transpose();
            (held, total)
        };
        Ok(Final {
            fit,
            held_pose,
            total,
            contradiction,
            freed,
            evidence: evidence.filter(|_| !moving),
        })
    }
}

/// True when two lenses map some part of the image more than half a pixel apart. Below
/// that the table of one serves the other: the windows are demodulated against a phase
/// field a few hundredths of a radian off, and the fit takes each window's pixel
/// through the lens in use.
fn lens_moved(a: &Camera, b: &Camera) -> bool {
    let (w, h) = (a.width() as f64 - 1.0, a.height() as f64 - 1.0);
    let probes = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (w / 2.0, h / 2.0)];
    probes.iter().any(|&(u, v)| {
        let p = nalgebra::Point2::new(u, v);
        !((b.normalized_to_pixel(a.pixel_to_normalized(p)) - p).norm() <= 0.5)
    })
}

/// The absolute measured phase of each window.
fn measured(windows: &[WindowPhase]) -> Vec<f64> {
    windows.iter().map(|w| w.predicted + w.residual).collect()
}
