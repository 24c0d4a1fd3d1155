//! TIMESYNC (#111): answering the autopilot's requests and estimating the offset of
//! its clock from ours.
//!
//! A request carries `ts1` = the requester's time and `tc1 = 0`; the answer echoes `ts1`
//! and puts the responder's time in `tc1`. For our own requests, the NTP midpoint
//! assumes a symmetric path: offset = tc1 - (ts1 + t_receive) / 2, with error at most
//! half the round trip. So replies with a long round trip are dropped, and the rest are
//! smoothed by a running mean that becomes an exponential filter; a run of consistent
//! jumps (the autopilot rebooted) restarts the estimate.

/// Our requests remembered for matching replies (1 Hz requests: 4 s of history).
const PENDING: usize = 4;
/// Weight of a new sample once the filter has warmed up.
const ALPHA: f64 = 0.1;
/// A sample further than this from the estimate is an outlier, ns.
const OUTLIER_NS: i64 = 100_000_000;
/// This many consecutive consistent outliers mean the autopilot's clock jumped.
const OUTLIERS_TO_RESET: u32 = 3;

/// TIMESYNC counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimesyncCounts {
    /// Requests from the autopilot we answered.
    pub answered: u64,
    /// Replies used for the offset.
    pub used: u64,
    /// Replies that matched none of our pending requests (or were for someone else).
    pub unmatched: u64,
    /// Replies dropped for a round trip above the limit (or negative).
    pub slow: u64,
    /// Replies dropped as outliers.
    pub outliers: u64,
    /// Restarts of the estimate after a clock jump.
    pub resets: u64,
}

/// The offset estimator.
#[derive(Debug, Clone)]
pub struct TimeSync {
    max_rtt_ns: u64,
    pending: [Option<i64>; PENDING],
    next_slot: usize,
    offset_ns: Option<f64>,
    samples: u32,
    outlier_run: u32,
    last_outlier: f64,
    counts: TimesyncCounts,
}

impl TimeSync {
    /// An estimator that ignores replies slower than `max_rtt_ns`.
    pub fn new(max_rtt_ns: u64) -> Self {
        Self {
            max_rtt_ns,
            pending: [None; PENDING],
            next_slot: 0,
            offset_ns: None,
            samples: 0,
            outlier_run: 0,
            last_outlier: 0.0,
            counts: TimesyncCounts::default(),
        }
    }

    /// Autopilot clock minus ours, ns, once one reply has been used.
    pub fn offset_ns(&self) -> Option<i64> {
        self.offset_ns.map(|o| o as i64)
    }

    /// Counters.
    pub fn counts(&self) -> TimesyncCounts {
        self.counts
    }

    /// Records a request we are about to send; returns its `ts1`.
    pub fn request(&mut self, now_ns: u64) -> i64 {
        let ts1 = clock_i64(now_ns);
        self.pending[self.next_slot] = Some(ts1);
        self.next_slot = (self.next_slot + 1) % PENDING;
        ts1
    }

    /// Notes that a request from the autopilot is being answered.
    pub fn note_answered(&mut self) {
        self.counts.answered += 1;
    }

    /// Notes a reply that was addressed to another system.
    pub fn note_unmatched(&mut self) {
        self.counts.unmatched += 1;
    }

    /// Takes a reply (`tc1 != 0`) received at `now_ns`.
    pub fn on_reply(&mut self, tc1: i64, ts1: i64, now_ns: u64) {
        let Some(slot) = self.pending.iter().position(|p| *p == Some(ts1)) else {
            self.counts.unmatched += 1;
            return;
        };
        self.pending[slot] = None;
        let now = i128::from(clock_i64(now_ns));
        let rtt = now - i128::from(ts1);
        if rtt < 0 || rtt > i128::from(self.max_rtt_ns) {
            self.counts.slow += 1;
            return;
        }
        // i128: tc1 is the autopilot's arbitrary i64 and must not overflow the midpoint.
        let sample = (i128::from(tc1) - (i128::from(ts1) + now) / 2) as f64;
        self.add_sample(sample);
    }

    fn add_sample(&mut self, sample: f64) {
        let Some(offset) = self.offset_ns else {
            self.restart(sample);
            return;
        };
        if (sample - offset).abs() > OUTLIER_NS as f64 {
            let consistent =
                self.outlier_run == 0 || (sample - self.last_outlier).abs() <= OUTLIER_NS as f64;
            self.outlier_run = if consistent { self.outlier_run + 1 } else { 1 };
            self.last_outlier = sample;
            self.counts.outliers += 1;
            if self.outlier_run >= OUTLIERS_TO_RESET {
                self.counts.resets += 1;
                self.restart(sample);
            }
            return;
        }
        self.outlier_run = 0;
        self.samples = self.samples.saturating_add(1);
        let weight = (1.0 / f64::from(self.samples)).max(ALPHA);
        self.offset_ns = Some(offset + weight * (sample - offset));
        self.counts.used += 1;
    }

    fn restart(&mut self, sample: f64) {
        self.offset_ns = Some(sample);
        self.samples = 1;
        self.outlier_run = 0;
        self.counts.used += 1;
    }
}

/// Our u64 clock as MAVLink's i64 timestamp (saturating; 292 years of uptime).
pub fn clock_i64(now_ns: u64) -> i64 {
    i64::try_from(now_ns).unwrap_or(i64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Simulates an exchange with an autopilot whose clock is ours + `offset`, with
    /// one-way delays `up` (to it) and `down` (back).
    fn exchange(ts: &mut TimeSync, now: u64, offset: i64, up: u64, down: u64) {
        let ts1 = ts.request(now);
        let tc1 = (now + up) as i64 + offset;
        ts.on_reply(tc1, ts1, now + up + down);
    }

    #[test]
    fn symmetric_path_gives_the_exact_offset() {
        let mut ts = TimeSync::new(50_000_000);
        let offset = 123_456_789_000;
        for k in 0..10 {
            exchange(
                &mut ts,
                1_000_000_000 * (k + 1),
                offset,
                2_000_000,
                2_000_000,
            );
        }
        assert_eq!(ts.offset_ns(), Some(offset));
        assert_eq!(ts.counts().used, 10);
    }

    #[test]
    fn asymmetric_error_is_bounded_by_half_the_asymmetry() {
        let mut ts = TimeSync::new(50_000_000);
        let offset = -5_000_000_000;
        for k in 0..20 {
            let up = 1_000_000 + (k % 3) * 1_000_000;
            exchange(&mut ts, 1_000_000_000 * (k + 1), offset, up, 1_000_000);
        }
        let err = (ts.offset_ns().unwrap() - offset).abs();
        assert!(err <= 1_000_000, "error {err} ns");
    }

    #[test]
    fn slow_and_unmatched_replies_are_ignored() {
        let mut ts = TimeSync::new(10_000_000);
        exchange(&mut ts, 1_000_000_000, 7, 20_000_000, 20_000_000);
        assert_eq!(ts.offset_ns(), None);
        assert_eq!(ts.counts().slow, 1);
        ts.on_reply(99, 42, 2_000_000_000);
        assert_eq!(ts.counts().unmatched, 1);
        assert_eq!(ts.offset_ns(), None);
    }

    #[test]
    fn one_outlier_is_rejected_a_clock_jump_restarts() {
        let mut ts = TimeSync::new(50_000_000);
        let mut t = 1_000_000_000;
        for _ in 0..5 {
            exchange(&mut ts, t, 1_000_000_000, 1_000_000, 1_000_000);
            t += 1_000_000_000;
        }
        exchange(&mut ts, t, 9_000_000_000, 1_000_000, 1_000_000);
        t += 1_000_000_000;
        assert_eq!(ts.offset_ns(), Some(1_000_000_000));
        for _ in 0..3 {
            exchange(&mut ts, t, -2_000_000_000, 1_000_000, 1_000_000);
            t += 1_000_000_000;
        }
        assert_eq!(ts.offset_ns(), Some(-2_000_000_000));
        assert_eq!(ts.counts().resets, 1);
    }
}
