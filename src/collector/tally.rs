//! What the launcher accumulates for its end-of-run summary, as the messages arrive
//! and in bounded memory: counters, histograms of the latencies and of the errors
//! against the reference, the controller's last mode changes, and small windows
//! for the two joins (a pose with its reference by time, a command with its pose by
//! sequence).
//!
//! A ground station runs for days: the collector used to keep every pose, reference
//! and command for the summary and grew by ~360 bytes a pose (issue 13 item 9).
//! Nothing here grows with the length of the run; every container has a fixed bound
//! (the `MAX_*` constants) and the histograms have a fixed range.

use std::collections::VecDeque;

use hdrhistogram::Histogram;
use shm_config::{ControlCommand, ControlMode, PoseMsg, ReferencePose};

/// References kept for the join with the poses: at most this many...
pub const MAX_REFERENCES: usize = 512;
/// ...and none older than this behind the newest. Truth is published at the frame's
/// capture time, before the frame, so the pose of a frame comes after its reference
/// by the render or estimate time (up to ~200 ms in the simulated flights, where the
/// service also carries 100 Hz of Vicon): 512 are 0.65 s at the 780 Hz of a fast
/// replay, and the 2 s keep a 20 Hz camera's window at 40 references.
pub const REFERENCE_WINDOW_NS: u64 = 2_000_000_000;
/// Poses whose reference has not come (yet): drained in the same tick, the
/// reference can come second; a pose with no reference at all (a V4L2 camera, a
/// lost reference) leaves this queue when it is full or when the references have
/// moved [`REFERENCE_WINDOW_NS`] past it, and is then one without a reference.
pub const MAX_WAITING_POSES: usize = 512;
/// Poses a command can still refer to: the controller may hold a pose 100 ms and
/// more before it uses it (`added_latency_ms`), 1024 poses are 1.3 s at 780 Hz.
pub const MAX_RECENT_POSES: usize = 1024;
/// Commands whose pose has not come (yet): the launcher drains the commands after
/// the poses, so a command can be of a pose published in between.
pub const MAX_WAITING_COMMANDS: usize = 64;
/// Mode changes printed; the earlier ones are only counted (a mode flapping for
/// days must not grow the launcher).
pub const MAX_MODE_CHANGES: usize = 64;
/// Refusal reasons counted by name; the estimator has 10, any further code (a
/// corrupt message) is counted as "other".
pub const MAX_REASONS: usize = 32;

/// Histogram precision: 3 significant digits, so a percentile is within 0.1 % of
/// the exact nearest-rank one (see [`Dist`]).
const SIGNIFICANT_DIGITS: u8 = 3;
/// The histograms' resolution at the bottom, fine units (ns, nm, ndeg): 1000 of them
/// are a µs, a µm, a µdeg, no coarser than the last digit the summary prints (1e-3
/// of a ms, a mm, a deg).
const LOWEST_DISCERNIBLE: u64 = 1000;

/// Percentiles of a sample set (nearest rank), in the printed unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub n: u64,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

/// A distribution of non-negative figures in fixed-point fine units (ns, nm, ndeg),
/// for percentiles. An hdrhistogram of [`SIGNIFICANT_DIGITS`]: a percentile is the
/// highest value equivalent to the exact nearest-rank one (at most 0.1 % above it,
/// or 512 fine units near zero), capped to the exact min and max, which are kept
/// beside it (a max never loses digits). Values above the histogram's range count at
/// its top, so a percentile there reads as the range's end; the max stays exact.
/// Fixed memory: about 200 KB of counts, allocated once.
pub struct Dist {
    hist: Histogram<u64>,
    min: u64,
    max: u64,
    /// Fine units in one printed unit (1e6: ns in a ms); a power of ten, so that
    /// a figure printed exactly stays exact.
    per_unit: f64,
}

impl Dist {
    fn new(highest: u64, per_unit: f64) -> Self {
        Self {
            hist: Histogram::new_with_bounds(LOWEST_DISCERNIBLE, highest, SIGNIFICANT_DIGITS)
                .expect("constant histogram bounds are valid"),
            min: u64::MAX,
            max: 0,
            per_unit,
        }
    }

    /// A latency, ns, printed in ms; range up to an hour.
    fn latency() -> Self {
        Self::new(3_600_000_000_000, 1e6)
    }

    pub fn record(&mut self, value: u64) {
        self.hist.saturating_record(value);
        self.min = self.min.min(value);
        self.max = self.max.max(value);
    }

    pub fn spread(&self) -> Option<Spread> {
        if self.hist.is_empty() {
            return None;
        }
        let printed = |v: u64| v as f64 / self.per_unit;
        let at = |q: f64| printed(self.hist.value_at_quantile(q).clamp(self.min, self.max));
        Some(Spread {
            n: self.hist.len(),
            p50: at(0.5),
            p99: at(0.99),
            max: printed(self.max),
        })
    }
}

/// A figure in fine units, rounded; a NaN (a corrupt pose) counts as the largest.
fn fixed(x: f64) -> u64 {
    if x.is_nan() {
        u64::MAX
    } else {
        // `as` saturates: negatives to 0, infinity to u64::MAX.
        x.round() as u64
    }
}

/// A frame with pixels: one without (corrupt, or no pose to render) was stamped when
/// sent, had no exposure, and says nothing about the camera.
pub fn exposed(p: &PoseMsg) -> bool {
    p.is_valid() || p.reason != estimator::Reason::BadFrame.code()
}

/// Angle between two rotations given as (w, x, y, z), rad.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>().abs();
    2.0 * dot.min(1.0).acos()
}

/// Records `to - from` when both are stamped in order (a clock disagreement or a
/// missing stamp says nothing about the stage).
fn span(d: &mut Dist, from: u64, to: u64) {
    if from > 0 && to >= from {
        d.record(to - from);
    }
}

/// The latency of each stage of a pose, ns (printed in ms).
pub struct Latencies {
    /// Exposure -> frame sent, the camera's own (frames with pixels only).
    pub camera: Dist,
    pub sent_to_received: Dist,
    pub received_to_estimate: Dist,
    pub estimate: Dist,
    pub estimate_to_sent: Dist,
    /// Frame sent -> pose sent, the ground station's own.
    pub frame_to_pose: Dist,
    /// Exposure -> pose sent (frames with pixels only).
    pub exposure_to_pose: Dist,
}

impl Latencies {
    fn new() -> Self {
        Self {
            camera: Dist::latency(),
            sent_to_received: Dist::latency(),
            received_to_estimate: Dist::latency(),
            estimate: Dist::latency(),
            estimate_to_sent: Dist::latency(),
            frame_to_pose: Dist::latency(),
            exposure_to_pose: Dist::latency(),
        }
    }

    fn record(&mut self, p: &PoseMsg) {
        if exposed(p) {
            span(&mut self.camera, p.capture_ns, p.frame_publish_ns);
            span(&mut self.exposure_to_pose, p.capture_ns, p.publish_ns);
        }
        span(&mut self.sent_to_received, p.frame_publish_ns, p.receive_ns);
        span(
            &mut self.received_to_estimate,
            p.receive_ns,
            p.estimate_start_ns,
        );
        span(&mut self.estimate, p.estimate_start_ns, p.estimate_end_ns);
        span(&mut self.estimate_to_sent, p.estimate_end_ns, p.publish_ns);
        span(&mut self.frame_to_pose, p.frame_publish_ns, p.publish_ns);
    }
}

/// The controller's mode changes: the last [`MAX_MODE_CHANGES`], and how many came
/// before them.
pub struct ModeLog {
    changes: VecDeque<(u64, ControlMode)>,
    earlier: u64,
    /// The first change's time: the times printed are since it.
    first_ns: u64,
}

impl ModeLog {
    fn new() -> Self {
        Self {
            changes: VecDeque::with_capacity(MAX_MODE_CHANGES),
            earlier: 0,
            first_ns: 0,
        }
    }

    fn record(&mut self, t_ns: u64, mode: ControlMode) {
        if self.changes.back().is_some_and(|(_, prev)| *prev == mode) {
            return;
        }
        if self.changes.is_empty() {
            self.first_ns = t_ns;
        }
        if self.changes.len() >= MAX_MODE_CHANGES {
            self.changes.pop_front();
            self.earlier += 1;
        }
        self.changes.push_back((t_ns, mode));
    }

    pub fn is_empty(&self) -> bool {
        self.changes.is_empty()
    }

    /// Changes before the ones kept.
    pub fn earlier(&self) -> u64 {
        self.earlier
    }

    /// The kept changes, oldest first, with their time since the first change, ns.
    pub fn changes(&self) -> impl Iterator<Item = (u64, ControlMode)> + '_ {
        self.changes
            .iter()
            .map(|(t, m)| (t.saturating_sub(self.first_ns), *m))
    }
}

/// What the error join needs of a pose or a reference.
#[derive(Debug, Clone, Copy)]
struct Held {
    t_ns: u64,
    valid: bool,
    position: [f64; 3],
    quaternion_wxyz: [f64; 4],
}

/// What the command join needs of a pose.
#[derive(Debug, Clone, Copy)]
struct Stamps {
    sequence: u64,
    frame_publish_ns: u64,
    capture_ns: u64,
    exposed: bool,
}

/// The summary's figures, accumulated online (see the module's doc).
pub struct Tally {
    pub poses: u64,
    pub valid: u64,
    pub frames_dropped: u64,
    /// (reason code, poses refused for it), in the order first seen.
    refused: Vec<(u16, u64)>,
    /// Refusals past [`MAX_REASONS`] distinct codes.
    pub refused_other: u64,
    /// Poses (valid or not) joined with a reference of their capture time.
    pub with_reference: u64,
    /// Position error of the valid poses, nm (printed in mm).
    pub position_error: Dist,
    /// Attitude error of the valid poses, ndeg (printed in deg).
    pub attitude_error: Dist,
    pub latency: Latencies,
    /// Frame sent -> the first command made from its pose.
    pub capture_to_command: Dist,
    /// Exposure -> the first command made from its pose.
    pub exposure_to_command: Dist,
    pub modes: ModeLog,
    references: VecDeque<Held>,
    newest_reference_ns: u64,
    waiting_poses: VecDeque<Held>,
    recent_poses: VecDeque<Stamps>,
    /// (pose sequence, command time).
    waiting_commands: VecDeque<(u64, u64)>,
    last_command_pose_ns: u64,
}

impl Default for Tally {
    fn default() -> Self {
        Self::new()
    }
}

impl Tally {
    pub fn new() -> Self {
        Self {
            poses: 0,
            valid: 0,
            frames_dropped: 0,
            refused: Vec::with_capacity(MAX_REASONS),
            refused_other: 0,
            with_reference: 0,
            // Up to 1 km and 360 deg.
            position_error: Dist::new(1_000_000_000_000, 1e6),
            attitude_error: Dist::new(360_000_000_000, 1e9),
            latency: Latencies::new(),
            capture_to_command: Dist::latency(),
            exposure_to_command: Dist::latency(),
            modes: ModeLog::new(),
            references: VecDeque::with_capacity(MAX_REFERENCES),
            newest_reference_ns: 0,
            waiting_poses: VecDeque::with_capacity(MAX_WAITING_POSES),
            recent_poses: VecDeque::with_capacity(MAX_RECENT_POSES),
            waiting_commands: VecDeque::with_capacity(MAX_WAITING_COMMANDS),
            last_command_pose_ns: 0,
        }
    }

    /// (reason code, count) of the refused poses, in the order first seen.
    pub fn refused(&self) -> &[(u16, u64)] {
        &self.refused
    }

    pub fn reference(&mut self, r: &ReferencePose) {
        let held = Held {
            t_ns: r.t_ns,
            valid: true,
            position: r.position,
            quaternion_wxyz: r.quaternion_wxyz,
        };
        // The poses that came before it.
        let mut i = 0;
        while i < self.waiting_poses.len() {
            if self.waiting_poses[i].t_ns == r.t_ns {
                if let Some(p) = self.waiting_poses.remove(i) {
                    self.score(&p, &held);
                }
            } else {
                i += 1;
            }
        }
        if self.references.len() >= MAX_REFERENCES {
            self.references.pop_front();
        }
        self.references.push_back(held);
        self.newest_reference_ns = self.newest_reference_ns.max(r.t_ns);
        let horizon = self.newest_reference_ns.saturating_sub(REFERENCE_WINDOW_NS);
        while self.references.front().is_some_and(|r| r.t_ns < horizon) {
            self.references.pop_front();
        }
        // Their reference would be out of the window by now: given up.
        while self.waiting_poses.front().is_some_and(|p| p.t_ns < horizon) {
            self.waiting_poses.pop_front();
        }
    }

    pub fn pose(&mut self, p: &PoseMsg) {
        self.poses += 1;
        self.frames_dropped = self.frames_dropped.saturating_add(p.frames_dropped.into());
        if p.is_valid() {
            self.valid += 1;
        } else {
            self.refuse(p.reason);
        }
        self.latency.record(p);

        let held = Held {
            t_ns: p.capture_ns,
            valid: p.is_valid(),
            position: p.position,
            quaternion_wxyz: p.quaternion_wxyz,
        };
        // The newest of a duplicated time, as a map by time would keep.
        let reference = self
            .references
            .iter()
            .rev()
            .find(|r| r.t_ns == p.capture_ns);
        match reference.copied() {
            Some(r) => self.score(&held, &r),
            None => {
                if self.waiting_poses.len() >= MAX_WAITING_POSES {
                    self.waiting_poses.pop_front();
                }
                self.waiting_poses.push_back(held);
            }
        }

        let stamps = Stamps {
            sequence: p.frame_sequence,
            frame_publish_ns: p.frame_publish_ns,
            capture_ns: p.capture_ns,
            exposed: exposed(p),
        };
        let mut i = 0;
        while i < self.waiting_commands.len() {
            if self.waiting_commands[i].0 == p.frame_sequence {
                if let Some((_, t)) = self.waiting_commands.remove(i) {
                    self.command_latency(&stamps, t);
                }
            } else {
                i += 1;
            }
        }
        if self.recent_poses.len() >= MAX_RECENT_POSES {
            self.recent_poses.pop_front();
        }
        self.recent_poses.push_back(stamps);
    }

    pub fn command(&mut self, c: &ControlCommand) {
        // The first command after each new pose: the loop's latency. The ticks
        // between poses reuse the pose and would only count its age.
        if c.pose_capture_ns != 0 && c.pose_capture_ns != self.last_command_pose_ns {
            self.last_command_pose_ns = c.pose_capture_ns;
            let pose = self
                .recent_poses
                .iter()
                .rev()
                .find(|s| s.sequence == c.pose_sequence);
            match pose.copied() {
                Some(s) => self.command_latency(&s, c.t_ns),
                None => {
                    if self.waiting_commands.len() >= MAX_WAITING_COMMANDS {
                        self.waiting_commands.pop_front();
                    }
                    self.waiting_commands.push_back((c.pose_sequence, c.t_ns));
                }
            }
        }
        if let Some(m) = c.mode() {
            self.modes.record(c.t_ns, m);
        }
    }

    fn refuse(&mut self, code: u16) {
        if let Some((_, n)) = self.refused.iter_mut().find(|(c, _)| *c == code) {
            *n += 1;
        } else if self.refused.len() < MAX_REASONS {
            self.refused.push((code, 1));
        } else {
            self.refused_other += 1;
        }
    }

    /// A pose joined with its reference.
    fn score(&mut self, p: &Held, r: &Held) {
        self.with_reference += 1;
        if !p.valid {
            return;
        }
        let d: f64 = (0..3)
            .map(|i| (p.position[i] - r.position[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        self.position_error.record(fixed(d * 1e9));
        let deg = angle_between(p.quaternion_wxyz, r.quaternion_wxyz).to_degrees();
        self.attitude_error.record(fixed(deg * 1e9));
    }

    /// The first command `t` made from the pose `s`. Both latencies from the same
    /// join, so that frames without an exposure (see [`exposed`]) are left out of
    /// both alike.
    fn command_latency(&mut self, s: &Stamps, t: u64) {
        if s.exposed {
            span(&mut self.capture_to_command, s.frame_publish_ns, t);
            span(&mut self.exposure_to_command, s.capture_ns, t);
        }
    }
}

#[cfg(test)]
mod tests;
