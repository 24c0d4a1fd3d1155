//! The recent reference poses, matched to frames by time.
//!
//! References (motion capture, truth) arrive on their own service and clock; a frame
//! gets the one nearest its capture time, and none when the nearest is further than
//! the configured age (a stale reference would seed wrong integers).

use std::collections::VecDeque;

use estimator::Pose;
use nalgebra::Vector3;
use shm_config::ReferencePose;

/// References kept (a few frame periods of a 100-200 Hz motion-capture system).
const KEEP: usize = 64;

#[derive(Default)]
pub struct References {
    recent: VecDeque<ReferencePose>,
}

impl References {
    pub fn push(&mut self, r: ReferencePose) {
        // The integers need the whole pose: a position-only reference (GPS without
        // attitude) cannot seed the roll and pitch fringes.
        if !r.has_attitude() {
            return;
        }
        let finite = r
            .position
            .iter()
            .chain(&r.quaternion_wxyz)
            .all(|v| v.is_finite());
        if !finite {
            return;
        }
        if self.recent.len() == KEEP {
            self.recent.pop_front();
        }
        self.recent.push_back(r);
    }

    /// The pose nearest `t_ns`, if within `max_age_ns`.
    pub fn near(&self, t_ns: u64, max_age_ns: u64) -> Option<Pose> {
        let best = self.recent.iter().min_by_key(|r| r.t_ns.abs_diff(t_ns))?;
        if best.t_ns.abs_diff(t_ns) > max_age_ns {
            return None;
        }
        let [w, x, y, z] = best.quaternion_wxyz;
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !(n > 0.5 && n < 1.5) {
            return None;
        }
        let p = best.position;
        Some(Pose::from_wxyz(Vector3::new(p[0], p[1], p[2]), w, x, y, z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t_ns: u64, x: f64) -> ReferencePose {
        ReferencePose {
            t_ns,
            position: [x, 0.0, 0.5],
            quaternion_wxyz: [0.0, 1.0, 0.0, 0.0],
            ..Default::default()
        }
    }

    #[test]
    fn nearest_within_age_only() {
        let mut r = References::default();
        assert!(r.near(100, 10).is_none());
        r.push(at(1_000, 0.1));
        r.push(at(2_000, 0.2));
        assert_eq!(r.near(1_900, 500).unwrap().position.x, 0.2);
        assert_eq!(r.near(1_200, 500).unwrap().position.x, 0.1);
        assert!(r.near(5_000, 500).is_none());
        let mut bad = at(3_000, f64::NAN);
        bad.position[0] = f64::NAN;
        r.push(bad);
        assert_eq!(r.near(3_000, 5_000).unwrap().position.x, 0.2);
    }
}
