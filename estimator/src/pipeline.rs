//! One frame to one [`Estimate`]: frame checks, the light stage, the lights pose, then
//! the method's solver.
//!
//! The light stage gates every method: a frame without exactly one plausible set of
//! five lights gives its [`Reason`] and tells the fringe solver the target was lost, so
//! the next good frame is a re-acquisition. Whatever a solver returns is checked again
//! here (finite, camera above the target, the five lights reprojecting where they were
//! seen) so that no method can hand out a pose the light evidence contradicts.

use crate::camera::Camera;
use crate::estimate::{Estimate, Fix, IntegerSource, Method, Reason};
use crate::image::RgbImage;
use crate::light::{LightFinder, LightOptions, LightSet};
use crate::moire::MoireSolver;
use crate::motion::{FrameMotion, FrameOutcome, MotionSources};
use crate::observation::Observation;
use crate::pose::Pose;
use crate::target::Target;
use crate::thesis::ThesisSolver;
use nalgebra::Vector3;

/// Options of the frame pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorOptions {
    pub lights: LightOptions,
    /// Largest distance, pixels, between where a returned pose puts a light and where the
    /// light was measured. The lights pose itself is within a fraction of a pixel; a
    /// fringe pose with slipped integers or a diverged fit is not.
    pub max_light_error_px: f64,
    /// Lowest camera height above the target plane accepted, metres.
    pub min_height: f64,
    /// Rolling-shutter readout, first row to last, seconds (0: a global shutter). A
    /// property of the camera, given beside its calibration file.
    pub readout_s: f64,
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        EstimatorOptions {
            lights: LightOptions::default(),
            max_light_error_px: 5.0,
            min_height: 0.02,
            readout_s: 0.0,
        }
    }
}

/// The method-specific part of the pipeline.
enum Solver {
    Lights,
    Thesis(Box<ThesisSolver>),
    Moire(Box<MoireSolver>),
}

impl Solver {
    fn lose(&mut self) {
        match self {
            Solver::Lights => {}
            Solver::Thesis(s) => s.lose(),
            Solver::Moire(s) => s.lose(),
        }
    }
}

/// Frames in, estimates out, for one camera, target and method. Keeps the light
/// stage's buffers and the solver's tracking state between frames: feed it the frames
/// of one stream in order.
pub struct Estimator {
    camera: Camera,
    target: Target,
    method: Method,
    options: EstimatorOptions,
    finder: LightFinder,
    solver: Solver,
    /// The previous frame gave a fix (for `reacquired` of the lights method).
    had_fix: bool,
    last_lights: Option<LightSet>,
    /// Where a rolling shutter's motion over a frame comes from ([`crate::motion`]).
    motion: MotionSources,
}

impl Estimator {
    pub fn new(camera: Camera, target: Target, method: Method, options: EstimatorOptions) -> Self {
        let solver = match method {
            Method::Lights => Solver::Lights,
            Method::Thesis => {
                Solver::Thesis(Box::new(ThesisSolver::new(camera.clone(), target.clone())))
            }
            Method::Moire => {
                Solver::Moire(Box::new(MoireSolver::new(camera.clone(), target.clone())))
            }
        };
        Estimator {
            finder: LightFinder::new(options.lights),
            camera,
            target,
            method,
            options,
            solver,
            had_fix: false,
            last_lights: None,
            motion: MotionSources::default(),
        }
    }

    pub fn method(&self) -> Method {
        self.method
    }
    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The moire solver, when that is the method (its lens belief and last frame's
    /// measurements, for diagnostics).
    pub fn moire(&self) -> Option<&crate::moire::MoireSolver> {
        match &self.solver {
            Solver::Moire(s) => Some(s),
            _ => None,
        }
    }

    /// The last frame's joint fit when it passed the integer and residual checks.
    fn consistent_fit(&self) -> Option<&crate::moire::fit::FitResult> {
        let report = self.moire()?.report();
        report.fit.as_ref().filter(|_| report.consistent)
    }

    /// The time offset, seconds, the last frame's observations (lights and windows)
    /// are centred on under a rolling shutter: 0 for a global one.
    fn observed_offset(&self, motion: &FrameMotion) -> f64 {
        let Some(m) = motion.known() else {
            return 0.0;
        };
        let windows = self.moire().map(|s| &s.report().windows[..]).unwrap_or(&[]);
        let lights = self.last_lights.iter().flat_map(|l| l.pixels);
        let rows: Vec<f64> = windows
            .iter()
            .map(|w| w.pixel.y)
            .chain(lights.map(|p| p.y))
            .collect();
        if rows.is_empty() {
            return 0.0;
        }
        m.row_offset_s(rows.iter().sum::<f64>() / rows.len() as f64)
    }

    /// The lights of the last frame, when the light stage found them.
    pub fn last_lights(&self) -> Option<&LightSet> {
        self.last_lights.as_ref()
    }

    /// Forget the tracking state (a new stream, a gap): the next fix re-acquires.
    pub fn reset(&mut self) {
        self.solver.lose();
        self.had_fix = false;
        self.motion.clear();
    }

    /// Estimates the pose of one frame. `reference` is an external pose for this frame
    /// (as the thesis used Vicon); the fringe solvers use it only on (re-)acquisition.
    pub fn estimate(&mut self, image: &RgbImage, t_ns: u64, reference: Option<&Pose>) -> Estimate {
        let motion = self.motion_at(t_ns);
        self.estimate_moving(image, t_ns, reference, &motion)
    }

    /// The camera's motion over a frame at `t_ns` as the estimator's own track has it:
    /// global without a readout, from the last fixes, else from the last lights poses.
    pub fn motion_at(&self, t_ns: u64) -> FrameMotion {
        let rows = self.camera.height() as usize;
        self.motion.frame_motion(self.options.readout_s, rows, t_ns)
    }

    /// [`Self::estimate`] with the motion over the frame given (from an inertial
    /// sensor, a reference, or a test's truth) instead of taken from the track.
    pub fn estimate_moving(
        &mut self,
        image: &RgbImage,
        t_ns: u64,
        reference: Option<&Pose>,
        motion: &FrameMotion,
    ) -> Estimate {
        let result = self.run(image, t_ns, reference, motion);
        if result.is_err() {
            self.solver.lose();
        }
        let outcome = FrameOutcome {
            t_ns,
            fix: result.as_ref().ok().map(|f| f.pose),
            fit: self.consistent_fit().map(|f| (f.pose, f.rate)),
            observed_offset_s: self.observed_offset(motion),
            lights: self
                .last_lights
                .filter(|l| l.cut.is_none())
                .map(|l| l.fit.pose),
        };
        self.motion.record(&outcome);
        self.had_fix = result.is_ok();
        result
    }

    fn run(
        &mut self,
        image: &RgbImage,
        t_ns: u64,
        reference: Option<&Pose>,
        motion: &FrameMotion,
    ) -> Estimate {
        self.last_lights = None;
        if let Solver::Moire(s) = &mut self.solver {
            s.clear_report();
        }
        if image.width() != self.camera.width() as usize
            || image.height() != self.camera.height() as usize
        {
            return Err(Reason::BadFrame);
        }
        let lights = self
            .finder
            .find_moving(image, &self.camera, &self.target, motion)?;
        self.last_lights = Some(lights);
        let fit = lights.fit;
        self.sane(&fit.pose, &lights, &self.camera)?;
        // A light cut by the border leaves four: enough for the joint fit with the
        // fringes, not for the methods that take their pose or their yaw from the lights.
        if lights.cut.is_some() && !matches!(self.solver, Solver::Moire(_)) {
            return Err(Reason::OutOfView);
        }
        let fix = match &mut self.solver {
            Solver::Lights => Fix {
                pose: fit.pose,
                uncertainty: fit.uncertainty,
                integers: IntegerSource::NotUsed,
                reacquired: !self.had_fix,
            },
            Solver::Thesis(s) => s.solve(&observation(image, &lights, t_ns, motion), reference)?,
            Solver::Moire(s) => s.solve(&observation(image, &lights, t_ns, motion), reference)?,
        };
        // The moire solver may have learnt that the camera file is off: where its pose
        // puts the lights is checked through the lens it used.
        let lens = match &self.solver {
            Solver::Moire(s) => s.fix_camera(),
            _ => &self.camera,
        };
        self.sane(&fix.pose, &lights, lens)?;
        Ok(fix)
    }

    /// The checks every returned pose passes.
    fn sane(&self, pose: &Pose, lights: &LightSet, camera: &Camera) -> Result<(), Reason> {
        if !pose.is_finite() || pose.position.z < self.options.min_height {
            return Err(Reason::FitFailed);
        }
        let world = self.target.light_positions();
        for k in (0..5).filter(|&k| lights.cut != Some(k)) {
            let (w, px) = (world[k], lights.pixels[k]);
            let p = pose.target_to_camera(&Vector3::new(w.x, w.y, 0.0));
            match camera.project(&p) {
                Some(q) if (q - px).norm() <= self.options.max_light_error_px => {}
                _ => return Err(Reason::FitFailed),
            }
        }
        Ok(())
    }
}

fn observation<'a>(
    image: &RgbImage<'a>,
    lights: &LightSet,
    t_ns: u64,
    motion: &FrameMotion,
) -> Observation<'a> {
    Observation {
        image: *image,
        lights: lights.pixels,
        cut: lights.cut,
        lights_pose: lights.fit.pose,
        lights_rms_px: lights.fit.rms_px,
        t_ns,
        motion: motion.known(),
    }
}
