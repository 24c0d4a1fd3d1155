//! Message counts and drop counts from sequence numbers.
//!
//! Frames carry the source's `sequence` (every frame handed out, from 0) and poses the
//! `frame_sequence` of their frame plus the estimator's own count of frames it skipped
//! (`frames_dropped`). So, seen from a subscriber:
//! - a gap in frame sequences is a frame this subscriber never got (its queue
//!   overflowed: safe overflow drops the oldest rather than block the source);
//! - a gap in pose frame sequences beyond `frames_dropped` is a pose lost between the
//!   estimator and this subscriber;
//! - a sequence going backwards is a restarted source (counted, tracking restarts).

/// Follows one sequence-numbered stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SequenceTracker {
    last: Option<u64>,
    /// Messages seen.
    pub received: u64,
    /// Sequence numbers skipped between consecutive messages.
    pub missing: u64,
    /// Times the sequence went backwards or repeated (source restarted).
    pub restarts: u64,
}

impl SequenceTracker {
    /// Takes the next sequence number; returns how many were skipped before it.
    pub fn observe(&mut self, seq: u64) -> u64 {
        self.received += 1;
        let skipped = match self.last {
            Some(last) if seq > last => seq - last - 1,
            Some(_) => {
                self.restarts += 1;
                0
            }
            None => 0,
        };
        self.missing += skipped;
        self.last = Some(seq);
        skipped
    }
}

/// The counts of one interval (or of the whole run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Frame headers seen on the frame service.
    pub frames: u64,
    /// Frames this monitor's frame subscriber missed (its queue overflowed).
    pub frames_missed_here: u64,
    /// Frames flagged corrupt by the source.
    pub frames_corrupt: u64,
    /// Poses seen.
    pub poses: u64,
    /// Of which valid.
    pub valid_poses: u64,
    /// Frames the estimator skipped (sum of `frames_dropped`).
    pub estimator_dropped: u64,
    /// Poses lost between the estimator and this monitor.
    pub poses_lost: u64,
    /// Reference poses seen.
    pub references: u64,
    /// Poses whose capture->pose latency exceeded the configured budget.
    pub over_budget: u64,
    /// Commands of the landing controller seen.
    pub commands: u64,
}

impl Counts {
    /// Adds `other` (an interval into the total).
    pub fn add(&mut self, o: &Counts) {
        self.frames += o.frames;
        self.frames_missed_here += o.frames_missed_here;
        self.frames_corrupt += o.frames_corrupt;
        self.poses += o.poses;
        self.valid_poses += o.valid_poses;
        self.estimator_dropped += o.estimator_dropped;
        self.poses_lost += o.poses_lost;
        self.commands += o.commands;
        self.references += o.references;
        self.over_budget += o.over_budget;
    }
}

/// Per-second rate of `count` over `seconds` (0 for an empty interval).
pub fn rate(count: u64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        count as f64 / seconds
    } else {
        0.0
    }
}

/// Poses lost in transit given the pose's frame-sequence jump `skipped` and the
/// estimator's own count of skipped frames since its previous pose.
pub fn poses_lost(skipped: u64, estimator_dropped: u32) -> u64 {
    skipped.saturating_sub(u64::from(estimator_dropped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_and_restarts_are_counted() {
        let mut t = SequenceTracker::default();
        assert_eq!(t.observe(5), 0); // first message: nothing known before it
        assert_eq!(t.observe(6), 0);
        assert_eq!(t.observe(9), 2); // 7 and 8 missing
        assert_eq!(t.observe(0), 0); // source restarted
        assert_eq!(t.observe(1), 0);
        assert_eq!(t.observe(1), 0); // a repeat counts as a restart, never as a gap
        assert_eq!(
            t,
            SequenceTracker {
                last: Some(1),
                received: 6,
                missing: 2,
                restarts: 2
            }
        );
    }

    #[test]
    fn estimator_skips_are_not_transit_losses() {
        // The estimator skipped 3 frames and says so: nothing lost in transit.
        assert_eq!(poses_lost(3, 3), 0);
        // It skipped 1 but 3 frame numbers are missing: 2 poses were lost.
        assert_eq!(poses_lost(3, 1), 2);
        // A corrupt count larger than the jump never goes negative.
        assert_eq!(poses_lost(0, 7), 0);
        assert_eq!(rate(30, 1.5), 20.0);
        assert_eq!(rate(30, 0.0), 0.0);
        let mut a = Counts {
            poses: 2,
            ..Default::default()
        };
        a.add(&Counts {
            poses: 3,
            frames: 1,
            ..Default::default()
        });
        assert_eq!((a.poses, a.frames), (5, 1));
    }
}
