//! The `thesis` method (Tournier, MIT 2006, chapters 2-3), with its small-angle
//! equations replaced by their exact forms where that is cheap.
//!
//! Per frame ([`ThesisSolver::solve`]):
//! 1. the red dots give the target plane in the image (a homography, to locate the
//!    fringes), the altitude (eq. 2.23, four sides) and the yaw (eq. 2.24, EB and DC),
//!    the tilt removed with the current roll/pitch ([`dots`]);
//! 2. each of the four strips is sampled in target coordinates and its phase at the
//!    start measured by the single-bin fit at the known moire period ([`crate::fringe`]);
//! 3. the integers: seeded on acquisition (reference, else the lights' pose), unwrapped
//!    from frame to frame afterwards, checked down the ladder lights -> coarse -> fine
//!    (section 2.4, [`integers`]);
//! 4. X and Y from the unwrapped fine phases at the strip starts (eq. 2.16, exact
//!    refraction, [`crate::fringe::model`]);
//! 5. roll and pitch from the phase at the principal point (eqs. 2.21-2.22, [`tilt`]);
//! 6. steps 1, 4 and 5 are iterated (each needs the others' output; they converge in a
//!    few rounds), the strips re-fitted once at the converged height.

pub mod dots;
pub mod integers;
pub mod tilt;

use crate::camera::Camera;
use crate::estimate::{Estimate, Fix, IntegerSource, Reason, Uncertainty};
use crate::fringe::{self, Fringe, Quality, Sampling, StripPhase, StripProfile};
use crate::observation::Observation;
use crate::pose::Pose;
use crate::target::{Axis, Pitch, Target};
use dots::Dots;
use integers::{agree, unwrap_near};
use nalgebra::{Vector2, Vector3};
use std::f64::consts::PI;

/// Strip slots, in this order everywhere: X fine, X coarse, Y fine, Y coarse.
pub const X_FINE: usize = 0;
pub const X_COARSE: usize = 1;
pub const Y_FINE: usize = 2;
pub const Y_COARSE: usize = 3;

/// Every threshold of the thesis solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThesisOptions {
    pub sampling: Sampling,
    pub quality: Quality,
    /// Fit a linear brightness trend along each strip with the fringe. Off by default:
    /// over the ~1 period a coarse strip holds at 0.9 m the trend and the fringe are
    /// nearly collinear and the trend biased the coarse X by a third of a fine period.
    pub trend: bool,
    /// Largest fine-to-coarse residual, in fine periods, to trust the coarse integer check.
    pub coarse_tolerance: f64,
    /// Largest coarse-to-lights residual, in coarse periods.
    pub lights_tolerance: f64,
    /// Lights-pose motion beyond these between consecutive frames is a new acquisition
    /// (the static sets' independent poses; a relabelled target): m/s and rad/s, over at
    /// least `min_interval_ns`.
    pub max_speed: f64,
    pub max_rate: f64,
    pub min_interval_ns: u64,
    /// A gap longer than this between frames is a new acquisition, ns.
    pub max_gap_ns: u64,
    /// Rounds of the altitude / position / tilt iteration per pass (two passes).
    pub rounds: usize,
}

impl Default for ThesisOptions {
    fn default() -> Self {
        ThesisOptions {
            sampling: Sampling::default(),
            quality: Quality::default(),
            trend: false,
            coarse_tolerance: 0.3,
            lights_tolerance: 0.3,
            max_speed: 1.0,
            max_rate: 2.0,
            min_interval_ns: 50_000_000,
            max_gap_ns: 300_000_000,
            rounds: 4,
        }
    }
}

/// What the last solve measured, for logs, plots and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The four fringes (slot order), fitted at the final height.
    pub fringes: [Option<Fringe>; 4],
    /// Unwrapped start phases (slot order), radians.
    pub unwrapped: [f64; 4],
    /// Integers n of eq. 2.16: unwrapped = wrapped + 2 pi n.
    pub integers: [i64; 4],
    /// Whole periods the ladder corrected, per slot (0 normally).
    pub corrected: [i64; 4],
    /// Camera position from the coarse strips alone (X, Y).
    pub coarse_position: Vector2<f64>,
    /// Unwrapped fine phase at the principal point, X and Y strips (eq. 2.22).
    pub principal_phase: [f64; 2],
    /// Misfit of the dots to a homography, and the spread of the four altitudes.
    pub dots_rms_px: f64,
    pub altitude_spread: f64,
}

/// What is carried from one fix to the next.
#[derive(Debug, Clone, Copy)]
struct Track {
    unwrapped: [f64; 4],
    position: Vector3<f64>,
    lights: Pose,
    t_ns: u64,
}

/// The thesis path: see the module documentation.
#[derive(Debug, Clone)]
pub struct ThesisSolver {
    camera: Camera,
    target: Target,
    strips: [Option<StripPhase>; 4],
    pub options: ThesisOptions,
    track: Option<Track>,
    profiles: [StripProfile; 4],
    theta: Vec<f64>,
    last: Option<Diagnostics>,
}

impl ThesisSolver {
    pub fn new(camera: Camera, target: Target) -> ThesisSolver {
        ThesisSolver::with_options(camera, target, ThesisOptions::default())
    }

    pub fn with_options(camera: Camera, target: Target, options: ThesisOptions) -> ThesisSolver {
        let strip = |axis, pitch| {
            target
                .grating(axis, pitch)
                .map(|g| StripPhase::new(g, &target.stack))
        };
        let strips = [
            strip(Axis::X, Pitch::Fine),
            strip(Axis::X, Pitch::Coarse),
            strip(Axis::Y, Pitch::Fine),
            strip(Axis::Y, Pitch::Coarse),
        ];
        ThesisSolver {
            camera,
            target,
            strips,
            options,
            track: None,
            profiles: Default::default(),
            theta: Vec::with_capacity(512),
            last: None,
        }
    }

    /// The target was not in the last frame(s): the next fix re-derives the integers.
    pub fn lose(&mut self) {
        self.track = None;
    }

    /// True while the integers are being tracked.
    pub fn is_tracking(&self) -> bool {
        self.track.is_some()
    }

    /// What the last successful solve measured.
    pub fn diagnostics(&self) -> Option<&Diagnostics> {
        self.last.as_ref()
    }

    /// One frame. `reference` is used only to seed the integers on (re-)acquisition.
    /// Any refusal loses the track, so the next fix is a re-acquisition.
    pub fn solve(&mut self, obs: &Observation, reference: Option<&Pose>) -> Estimate {
        let result = self.run(obs, reference);
        match result {
            Ok((fix, track, diag)) => {
                self.track = Some(track);
                self.last = Some(diag);
                Ok(fix)
            }
            Err(reason) => {
                self.track = None;
                Err(reason)
            }
        }
    }

    /// Does the previous fix carry over to this frame? Not after a gap, a jump of the
    /// lights' pose, or time running backwards (another recording).
    fn continues(&self, t: &Track, obs: &Observation) -> bool {
        let o = &self.options;
        if obs.t_ns < t.t_ns || obs.t_ns - t.t_ns > o.max_gap_ns || !obs.lights_pose.is_finite() {
            return false;
        }
        let dt = (obs.t_ns - t.t_ns).max(o.min_interval_ns) as f64 * 1e-9;
        let step = (obs.lights_pose.position - t.lights.position).norm();
        let turn = obs.lights_pose.angle_to(&t.lights);
        step <= o.max_speed * dt && turn <= o.max_rate * dt
    }

    fn strip(&self, slot: usize) -> Option<&StripPhase> {
        self.strips[slot].as_ref()
    }

    /// Camera (X, Y) from the unwrapped phases of the fine (or coarse) pair, eq. 2.16
    /// exact, alternating X and Y (each strip's phase depends weakly on the other
    /// coordinate through the ray angle).
    fn solve_xy(
        &self,
        unwrapped: &[f64; 4],
        coarse: bool,
        h: f64,
        guess: Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let (ix, iy) = if coarse {
            (X_COARSE, Y_COARSE)
        } else {
            (X_FINE, Y_FINE)
        };
        let (sx, sy) = (self.strip(ix)?, self.strip(iy)?);
        let mut c = guess;
        for _ in 0..3 {
            c.x = sx.solve_camera_along(unwrapped[ix], sx.start, sx.band_centre(), c.y, h)?;
            c.y = sy.solve_camera_along(unwrapped[iy], sy.start, sy.band_centre(), c.x, h)?;
        }
        Some(c)
    }

    /// Fits all four strips for a camera assumed at `c`; `Err(WeakFringes)` on a weak one.
    fn measure_all(&mut self, c: &Vector3<f64>) -> Result<[Option<Fringe>; 4], Reason> {
        let mut out = [None; 4];
        for (slot, o) in out.iter_mut().enumerate() {
            let Some(strip) = self.strips[slot].as_ref() else {
                continue;
            };
            let f = fringe::measure(
                &self.profiles[slot],
                strip,
                c,
                self.options.trend,
                &mut self.theta,
            )
            .ok_or(Reason::WeakFringes)?;
            self.options.quality.check(&f.fit)?;
            *o = Some(f);
        }
        Ok(out)
    }

    fn run(
        &mut self,
        obs: &Observation,
        reference: Option<&Pose>,
    ) -> Result<(Fix, Track, Diagnostics), Reason> {
        let img = &obs.image;
        if img.width() != self.camera.width() as usize
            || img.height() != self.camera.height() as usize
        {
            return Err(Reason::BadFrame);
        }
        let dots = Dots::new(&self.camera, &self.target, &obs.lights)?;
        let lights = obs.lights_pose;
        let lights_ok = lights.is_finite();
        let track = self.track.filter(|t| self.continues(t, obs));

        // Step 1 with the lights' tilt as the starting guess.
        let (mut roll, mut pitch) = if lights_ok {
            let (r, p, _) = lights.rpy();
            (r, p)
        } else {
            (0.0, 0.0)
        };
        let (mut h, _) = dots.altitude(roll, pitch).ok_or(Reason::FitFailed)?;
        let (mut yaw, _) = dots.yaw(roll, pitch).ok_or(Reason::FitFailed)?;
        let axis_point = dots.principal_target_point().ok_or(Reason::FitFailed)?;

        // Step 2: sample the strips where the dots put them.
        let map = dots.plane_map(&self.camera);
        for slot in 0..4 {
            if let Some(strip) = self.strips[slot].as_ref() {
                fringe::sample_strip(
                    img,
                    &map,
                    strip,
                    &self.options.sampling,
                    &mut self.profiles[slot],
                )?;
            }
        }

        // Step 3: where the integers come from.
        let (expected, source) = match (&track, reference) {
            (Some(t), _) => {
                let moved = lights.position.xy() - t.lights.position.xy();
                let p = t.position.xy() + moved;
                (Vector3::new(p.x, p.y, h), IntegerSource::Tracked)
            }
            (None, Some(r)) if r.is_finite() => (r.position, IntegerSource::Reference),
            (None, _) if lights_ok => (lights.position, IntegerSource::SelfSeeded),
            _ => return Err(Reason::NotSeeded),
        };
        if expected.z.is_nan() || expected.z <= 0.0 {
            return Err(Reason::NotSeeded);
        }
        let mut fringes = self.measure_all(&Vector3::new(expected.x, expected.y, h))?;
        let mut unwrapped = [0.0; 4];
        let mut integers = [0i64; 4];
        for slot in 0..4 {
            let (Some(f), Some(strip)) = (&fringes[slot], self.strip(slot)) else {
                continue;
            };
            let predicted = match &track {
                Some(t) => {
                    t.unwrapped[slot] + strip.start_phase(&expected)
                        - strip.start_phase(&t.position)
                }
                None => strip.start_phase(&expected),
            };
            (unwrapped[slot], integers[slot]) = unwrap_near(f.start_phase(), predicted);
        }

        // The ladder: lights -> coarse -> fine, per axis.
        let lights_xy = if lights_ok {
            lights.position.xy()
        } else {
            expected.xy()
        };
        let mut corrected = [0i64; 4];
        let have_coarse = self.strip(X_COARSE).is_some() && self.strip(Y_COARSE).is_some();
        let coarse_xy = if have_coarse {
            let c = self
                .solve_xy(&unwrapped, true, h, lights_xy)
                .ok_or(Reason::IntegerConflict)?;
            let tol = self.options.lights_tolerance;
            for (slot, got, want) in [(X_COARSE, c.x, lights_xy.x), (Y_COARSE, c.y, lights_xy.y)] {
                let period = self.strip(slot).map_or(0.0, |s| s.period_on_target(h));
                let a = agree(got, want, period, tol)?;
                corrected[slot] = a.periods;
            }
            self.shift(&mut unwrapped, &corrected);
            self.solve_xy(&unwrapped, true, h, lights_xy)
                .ok_or(Reason::IntegerConflict)?
        } else {
            lights_xy
        };
        let fine_xy = self
            .solve_xy(&unwrapped, false, h, coarse_xy)
            .ok_or(Reason::IntegerConflict)?;
        let tol = if have_coarse {
            self.options.coarse_tolerance
        } else {
            self.options.lights_tolerance
        };
        let mut fine_fix = [0i64; 4];
        for (slot, got, want) in [
            (X_FINE, fine_xy.x, coarse_xy.x),
            (Y_FINE, fine_xy.y, coarse_xy.y),
        ] {
            let period = self.strip(slot).map_or(0.0, |s| s.period_on_target(h));
            fine_fix[slot] = agree(got, want, period, tol)?.periods;
            corrected[slot] = fine_fix[slot];
        }
        self.shift(&mut unwrapped, &fine_fix);
        for slot in 0..4 {
            integers[slot] += corrected[slot];
        }

        // Steps 4-6: iterate altitude/yaw, X/Y and roll/pitch; re-fit at the final height.
        let mut c = Vector3::new(fine_xy.x, fine_xy.y, h);
        for pass in 0..2 {
            if pass == 1 {
                fringes = self.measure_all(&c)?;
                for slot in 0..4 {
                    if let Some(f) = &fringes[slot] {
                        let (u, _) = unwrap_near(f.start_phase(), unwrapped[slot]);
                        unwrapped[slot] = u;
                    }
                }
            }
            for _ in 0..self.options.rounds {
                let xy = self
                    .solve_xy(&unwrapped, false, h, c.xy())
                    .ok_or(Reason::FitFailed)?;
                c = Vector3::new(xy.x, xy.y, h);
                (roll, pitch) = tilt::roll_pitch(&c, &axis_point, yaw).ok_or(Reason::FitFailed)?;
                (h, _) = dots.altitude(roll, pitch).ok_or(Reason::FitFailed)?;
                (yaw, _) = dots.yaw(roll, pitch).ok_or(Reason::FitFailed)?;
            }
        }
        let xy = self
            .solve_xy(&unwrapped, false, h, c.xy())
            .ok_or(Reason::FitFailed)?;
        c = Vector3::new(xy.x, xy.y, h);
        let pose = Pose::from_rpy(c, roll, pitch, yaw);
        if !pose.is_finite() {
            return Err(Reason::FitFailed);
        }

        let (_, h_spread) = dots.altitude(roll, pitch).ok_or(Reason::FitFailed)?;
        let (_, yaw_spread) = dots.yaw(roll, pitch).ok_or(Reason::FitFailed)?;
        let uncertainty = self.uncertainty(&fringes, &c, h_spread, yaw_spread, dots.rms_px);
        let principal_phase = [X_FINE, Y_FINE].map(|slot| {
            let s = self.strip(slot).expect("fine strips always exist");
            let (along, across) = s.coords(axis_point);
            unwrapped[slot] + s.phase(&c, along, across) - s.start_phase(&c)
        });
        let diag = Diagnostics {
            fringes,
            unwrapped,
            integers,
            corrected,
            coarse_position: coarse_xy,
            principal_phase,
            dots_rms_px: dots.rms_px,
            altitude_spread: h_spread,
        };
        let fix = Fix {
            pose,
            uncertainty: Some(uncertainty),
            integers: source,
            reacquired: source != IntegerSource::Tracked,
        };
        let track = Track {
            unwrapped,
            position: c,
            lights: if lights_ok { lights } else { pose },
            t_ns: obs.t_ns,
        };
        Ok((fix, track, diag))
    }

    /// Moves each slot's unwrapped phase so its position moves by `-periods` periods:
    /// eq. 2.16 has the camera coordinate fall as the start phase grows.
    fn shift(&self, unwrapped: &mut [f64; 4], periods: &[i64; 4]) {
        for (u, &p) in unwrapped.iter_mut().zip(periods) {
            *u += 2.0 * PI * p as f64;
        }
    }

    /// One-sigma uncertainty: the fine phase noise and the altitude's lever on eq. 2.16
    /// for X and Y; altitude from the four sides' spread; tilt from X/Y over h and the
    /// dots' misfit; yaw from the two sides' spread.
    fn uncertainty(
        &self,
        fringes: &[Option<Fringe>; 4],
        c: &Vector3<f64>,
        h_spread: f64,
        yaw_spread: f64,
        dots_rms_px: f64,
    ) -> Uncertainty {
        let h = c.z;
        let (f, _) = self.camera.focal();
        let sigma_h = (h_spread / 2.0).max(2e-4 * h);
        let pixel_on_target = dots_rms_px.max(0.1) * h / f;
        let axis = |slot: usize| {
            let (Some(fr), Some(s)) = (&fringes[slot], self.strip(slot)) else {
                return f64::NAN;
            };
            let phase = fr.fit.phase_sigma / (2.0 * PI) * s.period_on_target(h);
            let (ca, _) = s.coords(c.xy());
            let lever = (0.5 * (s.start + s.end) - ca).abs();
            phase.hypot(lever * sigma_h / h).hypot(pixel_on_target)
        };
        let (sx, sy) = (axis(X_FINE), axis(Y_FINE));
        Uncertainty {
            position: [sx, sy, sigma_h],
            attitude: [
                sx.hypot(pixel_on_target) / h,
                sy.hypot(pixel_on_target) / h,
                yaw_spread.max(dots_rms_px.max(0.1) / f),
            ],
        }
    }
}
