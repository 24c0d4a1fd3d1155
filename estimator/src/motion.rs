//! The camera's motion within one frame, for a rolling shutter.
//!
//! A rolling-shutter camera exposes row r at `t + (r - (H - 1) / 2) * readout / H`
//! (CONVENTIONS.md, "Time of a frame"): at 0.35 m/s and 30 deg/s, with a 30 ms
//! readout, the top and bottom rows see the camera 10 mm and 0.9 degrees apart, so
//! the five lights are no rigid view of the target any more (the layout check refuses
//! them) and every fringe window sees its own attitude. The pose to report is the
//! middle row's.
//!
//! The estimator takes the motion from its own track ([`MotionTrack`]: the last fixes,
//! or the lights poses while it has none), velocity and angular rate with their rate
//! of change, extrapolated to the frame, and moves every measurement to the middle
//! row's time before any solver sees it ([`RowMotion`]): a light's centroid by where
//! the target point it shows moves in the image over its row's offset, a window's
//! phase by how its ray's phase changes with the attitude over its row's offset. The
//! solvers then solve a global-shutter frame.

use crate::camera::Camera;
use crate::moire::model::StripModel;
use crate::pose::Pose;
use nalgebra::{Point2, UnitQuaternion, Vector3};

/// Poses further apart than this are not differenced into a rate, ns.
pub const MAX_GAP_NS: u64 = 250_000_000;

/// Velocity of the camera in the target frame (m/s) and its angular rate in the
/// camera frame (rad/s: `R(t) = R(0) Exp(omega t)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rate {
    pub velocity: Vector3<f64>,
    pub omega: Vector3<f64>,
}

impl Rate {
    /// `pose` moved on by `dt` seconds at this rate.
    pub fn advance(&self, pose: &Pose, dt: f64) -> Pose {
        Pose::new(
            pose.position + self.velocity * dt,
            pose.rotation * UnitQuaternion::from_scaled_axis(self.omega * dt),
        )
    }
}

/// The last poses of a stream (up to [`MAX_SAMPLES`]), for the pose and rate at the
/// next frame.
#[derive(Debug, Clone, Default)]
pub struct MotionTrack {
    samples: Vec<(u64, Pose)>,
}

impl MotionTrack {
    /// Adds the pose of the frame at `t_ns`; a pose older than the last, or after a
    /// gap, restarts the track.
    pub fn push(&mut self, t_ns: u64, pose: Pose) {
        if !pose.is_finite() {
            return;
        }
        match self.samples.last() {
            Some(&(t, _)) if t_ns <= t || t_ns - t > MAX_GAP_NS => self.samples.clear(),
            _ => {}
        }
        if self.samples.len() == MAX_SAMPLES {
            self.samples.remove(0);
        }
        self.samples.push((t_ns, pose));
    }

    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The pose and rate at `t_ns` from the last `points` poses (2 to 5): a straight
    /// line through them, or with `accelerating` and three or more a parabola fitted
    /// by least squares (a vehicle weaving at 1.3 m/s^2 changes its speed by 0.1 m/s
    /// over the 75 ms between the middle of the last two frames and this one, which at
    /// a 30 ms readout would leave 1.4 mm at the image edges). Over five poses the
    /// parabola's slope at the end is about three times less noisy than through three.
    /// Positions are fitted in the target frame, rotations as rotation vectors from
    /// the last pose's (body frame). `None` with fewer than two poses or when the last
    /// is too old.
    pub fn predict(&self, t_ns: u64, accelerating: bool, points: usize) -> Option<(Pose, Rate)> {
        let n = self.samples.len().min(points.clamp(2, MAX_SAMPLES));
        let &(t_last, last) = self.samples.last()?;
        if n < 2 || t_ns < t_last || t_ns - t_last > MAX_GAP_NS {
            return None;
        }
        let used = &self.samples[self.samples.len() - n..];
        let dt = |t: u64| (t as f64 - t_last as f64) * 1e-9;
        let inv = last.rotation.inverse();
        let rows: Vec<(f64, [f64; 6])> = used
            .iter()
            .map(|(t, p)| {
                let w = (inv * p.rotation).scaled_axis();
                let d = p.position - last.position;
                (dt(*t), [d.x, d.y, d.z, w.x, w.y, w.z])
            })
            .collect();
        let degree = if accelerating && n >= 3 { 2 } else { 1 };
        let coef = polyfit(&rows, degree)?;
        let x = dt(t_ns);
        let value = |k: usize| coef[0][k] + coef[1][k] * x + coef[2][k] * x * x;
        let slope = |k: usize| coef[1][k] + 2.0 * coef[2][k] * x;
        let pose = Pose::new(
            last.position + Vector3::new(value(0), value(1), value(2)),
            last.rotation
                * UnitQuaternion::from_scaled_axis(Vector3::new(value(3), value(4), value(5))),
        );
        // The body rate at x: the rotation vector's slope is it to first order.
        let rate = Rate {
            velocity: Vector3::new(slope(0), slope(1), slope(2)),
            omega: Vector3::new(slope(3), slope(4), slope(5)),
        };
        (pose.is_finite()
            && rate
                .velocity
                .iter()
                .chain(&rate.omega)
                .all(|v| v.is_finite()))
        .then_some((pose, rate))
    }
}

/// Most poses a track keeps.
pub const MAX_SAMPLES: usize = 5;

/// Least-squares polynomial of `degree` (1 or 2) through `(x, y[6])` rows, per
/// component: `[c0, c1, c2]` with `c2 = 0` for a line. `None` if degenerate.
fn polyfit(rows: &[(f64, [f64; 6])], degree: usize) -> Option<[[f64; 6]; 3]> {
    let m = degree + 1;
    let mut ata = nalgebra::DMatrix::<f64>::zeros(m, m);
    let mut aty = nalgebra::DMatrix::<f64>::zeros(m, 6);
    for (x, y) in rows {
        let basis = [1.0, *x, x * x];
        for i in 0..m {
            for j in 0..m {
                ata[(i, j)] += basis[i] * basis[j];
            }
            for k in 0..6 {
                aty[(i, k)] += basis[i] * y[k];
            }
        }
    }
    let sol = ata.cholesky()?.solve(&aty);
    let mut out = [[0.0; 6]; 3];
    for i in 0..m {
        for k in 0..6 {
            out[i][k] = sol[(i, k)];
        }
    }
    Some(out)
}

/// Where the estimator takes a frame's motion from: the poses of its recent fixes,
/// of fits the precision gate refused but the integer and residual checks passed, and
/// of the lights alone, tried in that order. (The rate a refused fit measures within
/// its own frame was tried as the start instead: 1-12 deg/s off, no better.)
///
/// A fit's poses are stored at the time its observations are centred on (the mean
/// row time of its lights and windows), not the middle row's: that is the pose the
/// frame itself pins down, whatever the rate it was given, while the middle row's is
/// extrapolated from it with that rate. Differences of such poses give the rate
/// without the feedback of a rate error through the extrapolation.
#[derive(Debug, Clone, Default)]
pub struct MotionSources {
    fixes: MotionTrack,
    fits: MotionTrack,
    lights: MotionTrack,
}

/// What one frame left for the motion: its time, its fix's pose, its joint fit's pose
/// and measured rate when the fit was consistent, the time offset its observations
/// are centred on, and the lights pose.
#[derive(Debug, Clone, Copy)]
pub struct FrameOutcome {
    pub t_ns: u64,
    pub fix: Option<Pose>,
    pub fit: Option<(Pose, Option<Rate>)>,
    pub observed_offset_s: f64,
    pub lights: Option<Pose>,
}

impl MotionSources {
    pub fn clear(&mut self) {
        *self = MotionSources::default();
    }

    /// The motion over a frame at `t_ns` of a camera with `readout_s` and `rows`.
    pub fn frame_motion(&self, readout_s: f64, rows: usize, t_ns: u64) -> FrameMotion {
        let tracks = [
            (&self.fixes, TrackKind::Fixes),
            (&self.fits, TrackKind::Fits),
            (&self.lights, TrackKind::Lights),
        ];
        let mut motion = FrameMotion::Global;
        for (track, kind) in tracks {
            motion = FrameMotion::of_frame(readout_s, rows, track, t_ns, kind);
            if !matches!(motion, FrameMotion::Unknown { .. }) {
                break;
            }
        }
        motion
    }

    /// Takes what a frame left.
    pub fn record(&mut self, o: &FrameOutcome) {
        let observed = |pose: &Pose, rate: Option<Rate>| {
            let shift = (o.observed_offset_s * 1e9).round() as i64;
            let t = o.t_ns.checked_add_signed(shift)?;
            Some((
                t,
                rate.map_or(*pose, |r| r.advance(pose, o.observed_offset_s)),
            ))
        };
        let fit_rate = o.fit.and_then(|(_, r)| r);
        if let Some((t, pose)) = o.fix.and_then(|p| observed(&p, fit_rate)) {
            self.fixes.push(t, pose);
        }
        if let Some((t, pose)) = o.fit.and_then(|(p, r)| observed(&p, r)) {
            self.fits.push(t, pose);
        }
        if let Some(p) = o.lights {
            self.lights.push(o.t_ns, p);
        }
    }
}

/// What the estimator knows of the camera's motion over a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameMotion {
    /// Every row at the frame's time (a global shutter, or no readout configured).
    Global,
    /// A rolling shutter with the motion from the track of fixes.
    Known(RowMotion),
    /// A rolling shutter with the motion from refused fits or the lights poses alone
    /// (before the first fix): used to move the lights, but the layout keeps limits
    /// as wide as the rate may still be off.
    Estimated(RowMotion),
    /// A rolling shutter before the track has a rate (acquisition).
    Unknown { readout_s: f64 },
}

/// The fastest image motion the light layout allows for before the track knows it,
/// pixels per second: 0.35 m/s at 0.45 m through the eye camera's 525 px focal length
/// (410 px/s), rounded. Over half a readout (the lights span about half the rows).
pub const MAX_IMAGE_SPEED_PX_S: f64 = 400.0;

impl FrameMotion {
    /// The motion for a frame at `t_ns` of a camera whose readout is `readout_s`
    /// (0: global) with `rows` rows, from the track.
    /// A track of fixes is trusted with its rate's change ([`FrameMotion::Known`]);
    /// the others give a constant rate ([`FrameMotion::Estimated`]).
    pub fn of_frame(
        readout_s: f64,
        rows: usize,
        track: &MotionTrack,
        t_ns: u64,
        kind: TrackKind,
    ) -> FrameMotion {
        if readout_s.is_nan() || readout_s <= 0.0 || rows == 0 {
            return FrameMotion::Global;
        }
        let fixes = kind == TrackKind::Fixes;
        match track.predict(t_ns, kind != TrackKind::Lights, kind.points()) {
            Some((pose, rate)) => {
                let (sigma_velocity, sigma_omega) = kind.rate_sigma();
                let m = RowMotion {
                    pose,
                    rate,
                    readout_s,
                    rows,
                    sigma_velocity,
                    sigma_omega,
                };
                if fixes {
                    FrameMotion::Known(m)
                } else {
                    FrameMotion::Estimated(m)
                }
            }
            None => FrameMotion::Unknown { readout_s },
        }
    }

    /// How far, pixels, the lights of an unknown motion can be from a rigid view.
    pub fn skew_allowance_px(&self) -> f64 {
        match self {
            FrameMotion::Unknown { readout_s } => 0.5 * readout_s * MAX_IMAGE_SPEED_PX_S,
            FrameMotion::Estimated(m) => {
                let trust = (m.sigma_velocity / TrackKind::Lights.rate_sigma().0).min(1.0);
                0.5 * m.readout_s * MAX_IMAGE_SPEED_PX_S * trust
            }
            _ => 0.0,
        }
    }

    pub fn known(&self) -> Option<RowMotion> {
        match self {
            FrameMotion::Known(m) | FrameMotion::Estimated(m) => Some(*m),
            _ => None,
        }
    }
}

/// The motion of one rolling-shutter frame: its predicted pose (the middle row's) and
/// rate, and the row timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowMotion {
    pub pose: Pose,
    pub rate: Rate,
    /// First row to last, seconds.
    pub readout_s: f64,
    pub rows: usize,
    /// One-sigma of the rate as given (m/s, rad/s): the prior under which the joint
    /// fit corrects it from the frame itself.
    pub sigma_velocity: f64,
    pub sigma_omega: f64,
}

/// Where a track's poses come from, which says how well it knows the rate at the next
/// frame (one-sigma velocity m/s, angular rate rad/s) and whether it follows the rate's
/// change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackKind {
    /// Fixes: poses to 0.1 mm and 0.01 degrees. Measured on a 0.35 m/s, 30 deg/s
    /// approach through a 30 ms readout: 5 mm/s and 1.2 deg/s median, 13 mm/s and
    /// 4.3 deg/s at the 90th percentile.
    Fixes,
    /// Fits the precision gate refused but the integer and residual checks passed:
    /// about 1 mm and 0.05 degrees.
    Fits,
    /// The lights poses alone: on that approach 0.02-0.23 m/s and 6-21 deg/s off.
    Lights,
}

impl TrackKind {
    /// Poses the rate is fitted over: a parabola through the last three fixes or
    /// refused fits, a line through the last two lights poses. (A parabola over five
    /// refused fits averages their noise but not a weave's changing yaw rate: on the
    /// 30 deg/s approach it left 5-12 deg/s against 3-6 through three.)
    pub fn points(self) -> usize {
        match self {
            TrackKind::Fixes | TrackKind::Fits => 3,
            TrackKind::Lights => 2,
        }
    }

    pub fn rate_sigma(self) -> (f64, f64) {
        match self {
            TrackKind::Fixes => (0.03, 0.05),
            TrackKind::Fits => (0.06, 0.1),
            TrackKind::Lights => (0.3, 0.5),
        }
    }
}

impl RowMotion {
    /// Time of row `row` (fractional) from the middle row, seconds.
    pub fn row_offset_s(&self, row: f64) -> f64 {
        (row - (self.rows as f64 - 1.0) / 2.0) * self.readout_s / self.rows as f64
    }

    /// How far the camera moves between the middle row and the first or last, m: what
    /// a strip's footprint needs in margin.
    pub fn position_spread(&self) -> f64 {
        self.rate.velocity.norm() * self.readout_s / 2.0
    }

    /// Where the target-plane point seen at `px` would have been seen by the middle
    /// row (distorted pixels); `px` itself when it cannot be worked out.
    pub fn unroll_pixel(&self, camera: &Camera, px: Point2<f64>) -> Point2<f64> {
        let tau = self.row_offset_s(px.y);
        let at_row = self.rate.advance(&self.pose, tau);
        // The point of the target plane (z = 0) the pixel's ray meets at the row's pose.
        let d = at_row.rotation * camera.pixel_ray(px);
        if d.z.is_nan() || d.z >= -1e-9 {
            return px;
        }
        let point = at_row.position + d * (-at_row.position.z / d.z);
        match camera.project(&self.pose.target_to_camera(&point)) {
            Some(q) if q.x.is_finite() && q.y.is_finite() => q,
            _ => px,
        }
    }

    /// How much more phase a window's ray `n` (normalised camera ray) at pixel row
    /// `row` shows than the middle row would, for attitude `pose`, rad: what is taken
    /// off its measured phase. 0 when the model has no phase for either ray.
    pub fn window_shift(&self, strip: &StripModel, pose: &Pose, n: &Vector3<f64>, row: f64) -> f64 {
        let tau = self.row_offset_s(row);
        let turned = pose.rotation * UnitQuaternion::from_scaled_axis(self.rate.omega * tau);
        match (
            strip.phase(&(turned * n)),
            strip.phase(&(pose.rotation * n)),
        ) {
            (Some(a), Some(b)) if (a - b).is_finite() => a - b,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose_at(t: f64) -> Pose {
        // Accelerating in x, constant in y, yawing faster and faster.
        Pose::from_rpy(
            Vector3::new(0.1 + 0.3 * t + 0.5 * t * t, 0.14 - 0.2 * t, 0.6),
            0.0,
            0.0,
            0.2 + 0.5 * t + 0.4 * t * t,
        )
    }

    #[test]
    fn three_poses_predict_the_next_pose_and_its_rate() {
        let mut track = MotionTrack::default();
        for k in 0..3 {
            track.push(k * 50_000_000, pose_at(k as f64 * 0.05));
        }
        let (pose, rate) = track.predict(150_000_000, true, 3).unwrap();
        let truth = pose_at(0.15);
        assert!((pose.position - truth.position).norm() < 1e-6, "{pose:?}");
        assert!(pose.angle_to(&truth) < 1e-4);
        // d/dt at 0.15 s: vx = 0.3 + 0.15, vy = -0.2; yaw rate 0.5 + 0.12.
        assert!(
            (rate.velocity - Vector3::new(0.45, -0.2, 0.0)).norm() < 1e-6,
            "{rate:?}"
        );
        assert!((rate.omega.norm() - 0.62).abs() < 1e-3, "{rate:?}");
    }

    #[test]
    fn a_gap_or_a_step_back_restarts_the_track() {
        let mut track = MotionTrack::default();
        track.push(0, pose_at(0.0));
        track.push(50_000_000, pose_at(0.05));
        assert!(track.predict(100_000_000, true, 3).is_some());
        assert!(track
            .predict(50_000_000 + MAX_GAP_NS + 1, true, 3)
            .is_none());
        track.push(40_000_000, pose_at(0.04));
        assert!(
            track.predict(90_000_000, true, 3).is_none(),
            "one pose left"
        );
    }

    #[test]
    fn a_pixel_is_moved_to_where_the_middle_row_saw_its_point() {
        let camera = Camera::default_eyecam();
        let pose = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.0, 0.0, 0.0);
        let rate = Rate {
            velocity: Vector3::new(0.4, 0.0, 0.0),
            omega: Vector3::zeros(),
        };
        let m = RowMotion {
            pose,
            rate,
            readout_s: 0.03,
            rows: 480,
            sigma_velocity: 0.03,
            sigma_omega: 0.05,
        };
        // A point low in the image: the rolling camera sees it where its own row's
        // pose puts it (found by iterating row -> time -> projection).
        let point = Vector3::new(0.16, 0.26, 0.0);
        let mid = camera.project(&pose.target_to_camera(&point)).unwrap();
        let mut seen = mid;
        for _ in 0..10 {
            let at_row = rate.advance(&pose, m.row_offset_s(seen.y));
            seen = camera.project(&at_row.target_to_camera(&point)).unwrap();
        }
        assert!(
            (seen - mid).norm() > 2.0,
            "the test point must move: {seen} {mid}"
        );
        let back = m.unroll_pixel(&camera, seen);
        assert!((back - mid).norm() < 0.01, "{back} vs {mid}");
        // The middle row is where it is.
        let p = Point2::new(300.0, 239.5);
        assert!((m.unroll_pixel(&camera, p) - p).norm() < 1e-9);
    }
}
