//! Live accuracy: the error of each valid pose against the reference pose of its frame.
//!
//! A reference (motion capture, or the truth of a recording) holds at `t_ns`; a pose was
//! computed from the frame captured at `capture_ns`. They are paired by time, the latest
//! reference received winning among equal times, whichever of the two arrives first
//! (a replay publishes the truth before the pose, a motion-capture bridge may lag).
//! Errors go into HDR histograms in micrometres and microradians so that the live view
//! and the interval log show error percentiles exactly as they show latency ones.

use crate::latency::{new_histogram, record};
use hdrhistogram::Histogram;
use shm_config::messages::{PoseMsg, ReferencePose};
use std::collections::VecDeque;

/// Interval-log tag of the position errors (values in micrometres).
pub const POSITION_TAG: &str = "position_error_um";
/// Interval-log tag of the attitude errors (values in microradians).
pub const ANGLE_TAG: &str = "angle_error_urad";

/// Error of one pose against its reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Distance between the two camera positions, m.
    pub position_m: f64,
    /// Angle of the rotation taking one attitude to the other, rad (0..=pi).
    pub angle_rad: f64,
}

/// Error of pose (`p`, `q` as w, x, y, z) against reference (`rp`, `rq`); `None` when a
/// value is not finite or a quaternion has (near) zero norm (a corrupt message).
pub fn pose_error(p: [f64; 3], q: [f64; 4], rp: [f64; 3], rq: [f64; 4]) -> Option<PoseError> {
    let all = p.iter().chain(&q).chain(&rp).chain(&rq);
    if !all.into_iter().all(|v| v.is_finite()) {
        return None;
    }
    let norm = |v: &[f64; 4]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (nq, nr) = (norm(&q), norm(&rq));
    if nq < 1e-9 || nr < 1e-9 {
        return None;
    }
    let a: Vec<f64> = q.iter().map(|x| x / nq).collect();
    let mut b: Vec<f64> = rq.iter().map(|x| x / nr).collect();
    // q and -q are the same rotation: compare against the nearer sign.
    if a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>() < 0.0 {
        b.iter_mut().for_each(|x| *x = -*x);
    }
    // The rotation angle between unit quaternions is 4 atan2(|a-b|, |a+b|): well
    // conditioned at small angles, where 2 acos(a.b) loses all its digits.
    let diff = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let sum = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x + y).powi(2))
        .sum::<f64>()
        .sqrt();
    let angle_rad = 4.0 * diff.atan2(sum);
    let position_m = p
        .iter()
        .zip(&rp)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    Some(PoseError {
        position_m,
        angle_rad,
    })
}

/// Moire minus reference per axis of T: the cross-check of a live reference (a
/// bias along one axis shows here, where the distance alone would hide its sign).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisErrors {
    /// Sum of the signed differences x, y, z, m.
    pub sum_m: [f64; 3],
    /// Largest |difference| per axis, m.
    pub max_abs_m: [f64; 3],
    pub n: u64,
}

impl AxisErrors {
    pub fn add(&mut self, d: [f64; 3]) {
        for (i, v) in d.iter().enumerate() {
            self.sum_m[i] += v;
            self.max_abs_m[i] = self.max_abs_m[i].max(v.abs());
        }
        self.n += 1;
    }

    pub fn merge(&mut self, o: &AxisErrors) {
        for i in 0..3 {
            self.sum_m[i] += o.sum_m[i];
            self.max_abs_m[i] = self.max_abs_m[i].max(o.max_abs_m[i]);
        }
        self.n += o.n;
    }

    /// Mean signed difference per axis, m (zeros when empty).
    pub fn mean_m(&self) -> [f64; 3] {
        let n = self.n.max(1) as f64;
        self.sum_m.map(|s| s / n)
    }
}

/// References kept for pairing (a few seconds at motion-capture rates).
const REFERENCES_KEPT: usize = 1024;
/// Valid poses kept waiting for a late reference.
const POSES_KEPT: usize = 128;

/// Pairs poses with references and accumulates the errors.
#[derive(Debug)]
pub struct Accuracy {
    tolerance_ns: u64,
    references: VecDeque<ReferencePose>,
    waiting: VecDeque<PoseMsg>,
    /// Position errors, micrometres.
    pub position_um: Histogram<u64>,
    /// Attitude errors, microradians.
    pub angle_urad: Histogram<u64>,
    /// Poses that could not be scored (corrupt values).
    pub unscorable: u64,
    /// Moire minus reference, per axis.
    pub axes: AxisErrors,
}

impl Accuracy {
    /// `tolerance_ns`: largest |pose capture time - reference time| still paired (0 for
    /// recordings, whose truth carries the frame's exact capture time).
    pub fn new(tolerance_ns: u64) -> Self {
        Self {
            tolerance_ns,
            references: VecDeque::with_capacity(REFERENCES_KEPT),
            waiting: VecDeque::with_capacity(POSES_KEPT),
            position_um: new_histogram(),
            angle_urad: new_histogram(),
            unscorable: 0,
            axes: AxisErrors::default(),
        }
    }

    /// Takes a reference; scores the waiting poses it pairs with.
    pub fn add_reference(&mut self, r: ReferencePose) -> Vec<PoseError> {
        if self.references.len() == REFERENCES_KEPT {
            self.references.pop_front();
        }
        self.references.push_back(r);
        let mut scored = Vec::new();
        let mut i = 0;
        while i < self.waiting.len() {
            if self.waiting[i].capture_ns.abs_diff(r.t_ns) <= self.tolerance_ns {
                if let Some(p) = self.waiting.remove(i) {
                    scored.extend(self.score(&p, &r));
                }
            } else {
                i += 1;
            }
        }
        scored
    }

    /// Takes a pose; scores it when its reference is already here, else keeps it waiting.
    /// Invalid poses are not scored (they carry no pose).
    pub fn add_pose(&mut self, p: PoseMsg) -> Option<PoseError> {
        if !p.is_valid() {
            return None;
        }
        // Nearest in time; among equally near, the latest received (searched last-first).
        let best = self
            .references
            .iter()
            .rev()
            .filter(|r| r.t_ns.abs_diff(p.capture_ns) <= self.tolerance_ns)
            .min_by_key(|r| r.t_ns.abs_diff(p.capture_ns))
            .copied();
        match best {
            Some(r) => self.score(&p, &r),
            None => {
                if self.waiting.len() == POSES_KEPT {
                    self.waiting.pop_front();
                }
                self.waiting.push_back(p);
                None
            }
        }
    }

    fn score(&mut self, p: &PoseMsg, r: &ReferencePose) -> Option<PoseError> {
        let e = pose_error(p.position, p.quaternion_wxyz, r.position, r.quaternion_wxyz);
        match e {
            Some(e) => {
                self.axes
                    .add([0, 1, 2].map(|i| p.position[i] - r.position[i]));
                record(&mut self.position_um, (e.position_m * 1e6).round() as u64);
                record(&mut self.angle_urad, (e.angle_rad * 1e6).round() as u64);
            }
            None => self.unscorable += 1,
        }
        e
    }

    /// Poses scored so far.
    pub fn scored(&self) -> u64 {
        self.position_um.len()
    }

    /// Clears the error histograms (the references and waiting poses are kept).
    pub fn reset_histograms(&mut self) {
        self.position_um.reset();
        self.angle_urad.reset();
        self.unscorable = 0;
        self.axes = AxisErrors::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (w, x, y, z) of a rotation of `angle` about the unit `axis`.
    fn quat(axis: [f64; 3], angle: f64) -> [f64; 4] {
        let (s, c) = (angle / 2.0).sin_cos();
        [c, axis[0] * s, axis[1] * s, axis[2] * s]
    }

    #[test]
    fn errors_of_known_offsets() {
        let rq = quat([0.0, 0.0, 1.0], 0.3);
        // The same attitude, and the same rotation with the opposite sign.
        let e = pose_error([0.0; 3], rq, [0.0; 3], rq.map(|v| -v)).unwrap();
        assert!(e.angle_rad.abs() < 1e-12 && e.position_m == 0.0);
        // 3-4-5 position offset; 0.01 deg extra about x composed with the reference.
        let small = 0.01f64.to_radians();
        let d = quat([1.0, 0.0, 0.0], small);
        // q = rq * d (Hamilton product).
        let q = [
            rq[0] * d[0] - rq[1] * d[1] - rq[2] * d[2] - rq[3] * d[3],
            rq[0] * d[1] + rq[1] * d[0] + rq[2] * d[3] - rq[3] * d[2],
            rq[0] * d[2] - rq[1] * d[3] + rq[2] * d[0] + rq[3] * d[1],
            rq[0] * d[3] + rq[1] * d[2] - rq[2] * d[1] + rq[3] * d[0],
        ];
        let e = pose_error([0.3, 0.4, 1.0], q, [0.0, 0.0, 1.0], rq).unwrap();
        assert!((e.position_m - 0.5).abs() < 1e-12);
        assert!((e.angle_rad - small).abs() < 1e-12, "{}", e.angle_rad);
        // Half a turn.
        let e = pose_error(
            [0.0; 3],
            quat([0.0, 1.0, 0.0], 3.0),
            [0.0; 3],
            [1.0, 0.0, 0.0, 0.0],
        );
        assert!((e.unwrap().angle_rad - 3.0).abs() < 1e-12);
        // Corrupt values are refused, not scored.
        assert!(pose_error([f64::NAN, 0.0, 0.0], rq, [0.0; 3], rq).is_none());
        assert!(pose_error([0.0; 3], [0.0; 4], [0.0; 3], rq).is_none());
    }

    fn pose(capture_ns: u64, x: f64, valid: bool) -> PoseMsg {
        PoseMsg {
            capture_ns,
            position: [x, 0.0, 1.0],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            valid: valid as u8,
            ..Default::default()
        }
    }

    fn reference(t_ns: u64, x: f64) -> ReferencePose {
        ReferencePose {
            t_ns,
            position: [x, 0.0, 1.0],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        }
    }

    #[test]
    fn poses_pair_with_the_reference_of_their_frame_in_either_order() {
        let mut a = Accuracy::new(0);
        // Reference first, then the pose of that frame (1 mm off).
        assert!(a.add_reference(reference(100, 0.0)).is_empty());
        let e = a.add_pose(pose(100, 0.001, true)).unwrap();
        assert!((e.position_m - 0.001).abs() < 1e-12);
        // A pose of a frame without reference yet waits; its reference arrives later.
        assert!(a.add_pose(pose(200, 0.002, true)).is_none());
        let late = a.add_reference(reference(200, 0.0));
        assert_eq!(late.len(), 1);
        assert!((late[0].position_m - 0.002).abs() < 1e-12);
        // The latest of two references of the same time wins.
        a.add_reference(reference(300, 0.5));
        a.add_reference(reference(300, 0.0));
        let e = a.add_pose(pose(300, 0.0, true)).unwrap();
        assert!(e.position_m < 1e-12);
        // Invalid poses are never scored.
        assert!(a.add_pose(pose(300, 9.0, false)).is_none());
        assert_eq!(a.scored(), 3);
        // Max error recorded is 2 mm = 2000 um.
        assert!((a.position_um.max() as i64 - 2000).abs() <= 2);
    }

    #[test]
    fn a_tolerance_pairs_the_nearest_reference_in_time() {
        let mut a = Accuracy::new(1_000_000);
        a.add_reference(reference(10_000_000, 0.0));
        a.add_reference(reference(10_800_000, 0.1));
        // 0.3 ms from the second, 0.5 ms from the first.
        let e = a.add_pose(pose(10_500_000, 0.1, true)).unwrap();
        assert!(e.position_m < 1e-12);
        // 5 ms away from everything: waits.
        assert!(a.add_pose(pose(15_800_000, 0.0, true)).is_none());
    }
}
