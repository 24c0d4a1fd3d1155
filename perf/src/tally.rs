//! The monitor's running tallies: what each received message adds, and what one
//! reporting interval amounts to.
//!
//! Kept free of any transport so that it is tested with plain messages. Each interval
//! has its own histograms and counts (the live view and the interval log); at the end of
//! an interval they are added into the run's totals (the final summary) and reset.

use crate::accuracy::{Accuracy, AxisErrors, ANGLE_TAG, POSITION_TAG};
use crate::interval_log::{IntervalLog, LogError};
use crate::latency::{new_histogram, StageHistograms, Summary};
use crate::rates::{poses_lost, Counts, SequenceTracker};
use crate::stage::{pose_spans, CommandLatency, Stage};
use hdrhistogram::Histogram;
use shm_config::messages::{ControlCommand, FrameHeader, PoseMsg, ReferencePose};
use std::io::Write;
use std::time::Duration;

/// Error percentiles of one interval, m and rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AccuracySummary {
    pub scored: u64,
    pub position_p50_m: f64,
    pub position_p99_m: f64,
    pub position_max_m: f64,
    pub angle_p50_rad: f64,
    pub angle_p99_rad: f64,
    pub angle_max_rad: f64,
    /// Moire minus reference per axis (mean signed, max |.|).
    pub axes: AxisErrors,
}

impl AccuracySummary {
    fn of(position_um: &Histogram<u64>, angle_urad: &Histogram<u64>, axes: AxisErrors) -> Self {
        if position_um.is_empty() {
            return Self::default();
        }
        let q = |h: &Histogram<u64>, p: f64| h.value_at_quantile(p) as f64 * 1e-6;
        AccuracySummary {
            scored: position_um.len(),
            position_p50_m: q(position_um, 0.5),
            position_p99_m: q(position_um, 0.99),
            position_max_m: position_um.max() as f64 * 1e-6,
            angle_p50_rad: q(angle_urad, 0.5),
            angle_p99_rad: q(angle_urad, 0.99),
            angle_max_rad: angle_urad.max() as f64 * 1e-6,
            axes,
        }
    }
}

/// What one interval (or the whole run) amounts to.
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalSummary {
    /// Seconds since the monitor started, at the interval's end.
    pub at_s: f64,
    pub seconds: f64,
    pub stages: Vec<(Stage, Summary)>,
    pub counts: Counts,
    pub accuracy: AccuracySummary,
}

/// All the monitor knows.
#[derive(Debug)]
pub struct Tally {
    budget_ns: u64,
    interval: StageHistograms,
    total: StageHistograms,
    counts: Counts,
    total_counts: Counts,
    frames: SequenceTracker,
    poses: SequenceTracker,
    commands: CommandLatency,
    accuracy: Accuracy,
    total_position_um: Histogram<u64>,
    total_angle_urad: Histogram<u64>,
    total_axes: AxisErrors,
    run_seconds: f64,
}

impl Tally {
    /// `budget_ns`: the ground station's latency (frame sent on the frame service ->
    /// pose sent) above which a pose counts as over budget, 0: no budget. Not from the
    /// exposure: the camera's own latency (a render, a readout) is not the ground
    /// station's to keep. `tolerance_ns`: reference pairing tolerance (see
    /// [`Accuracy::new`]).
    pub fn new(budget_ns: u64, tolerance_ns: u64) -> Self {
        Self {
            budget_ns,
            interval: StageHistograms::new(),
            total: StageHistograms::new(),
            counts: Counts::default(),
            total_counts: Counts::default(),
            frames: SequenceTracker::default(),
            poses: SequenceTracker::default(),
            commands: CommandLatency::new(),
            accuracy: Accuracy::new(tolerance_ns),
            total_position_um: new_histogram(),
            total_angle_urad: new_histogram(),
            total_axes: AxisErrors::default(),
            run_seconds: 0.0,
        }
    }

    /// A pose taken off the service at `received_ns`.
    pub fn on_pose(&mut self, p: &PoseMsg, received_ns: u64) {
        let spans = pose_spans(p, received_ns);
        self.interval.record_spans(&spans);
        let c = &mut self.counts;
        c.poses += 1;
        c.valid_poses += u64::from(p.is_valid());
        c.estimator_dropped += u64::from(p.frames_dropped);
        // The first pose's `frames_dropped` may count frames from before the monitor.
        let skipped = self.poses.observe(p.frame_sequence);
        if self.poses.received > 1 {
            c.poses_lost += poses_lost(skipped, p.frames_dropped);
        }
        let own = crate::stage::span_ns(p.frame_publish_ns, p.publish_ns);
        if self.budget_ns > 0 && own.is_some_and(|t| t > self.budget_ns) {
            c.over_budget += 1;
        }
        self.accuracy.add_pose(*p);
        self.commands.on_pose(p);
    }

    /// A command of the landing controller: the first one after each new pose is
    /// timed from the pose's exposure ([`Stage::CaptureToCommand`]) and from its frame
    /// sent ([`Stage::FrameToCommand`]); poses are drained before commands, so the
    /// pose is known by then.
    pub fn on_command(&mut self, c: &ControlCommand) {
        self.counts.commands += 1;
        if let Some((exposure, sent)) = self.commands.on_command(c) {
            if let Some(ns) = exposure {
                self.interval.record(Stage::CaptureToCommand, ns);
            }
            if let Some(ns) = sent {
                self.interval.record(Stage::FrameToCommand, ns);
            }
        }
    }

    /// A frame header taken off the frame service.
    pub fn on_frame(&mut self, h: &FrameHeader) {
        self.counts.frames += 1;
        self.counts.frames_corrupt += u64::from(h.is_corrupt());
        self.counts.frames_missed_here += self.frames.observe(h.sequence);
    }

    /// A reference pose.
    pub fn on_reference(&mut self, r: &ReferencePose) {
        self.counts.references += 1;
        self.accuracy.add_reference(*r);
    }

    /// Ends the interval of `seconds` ending `at_s` into the run: appends its histograms
    /// to `log` (when logging), adds it to the totals, and starts the next one.
    pub fn roll<W: Write>(
        &mut self,
        at_s: f64,
        seconds: f64,
        log: Option<&mut IntervalLog<W>>,
    ) -> Result<IntervalSummary, LogError> {
        let summary = IntervalSummary {
            at_s,
            seconds,
            stages: Stage::ALL
                .iter()
                .map(|s| (*s, self.interval.summary(*s)))
                .collect(),
            counts: self.counts,
            accuracy: AccuracySummary::of(
                &self.accuracy.position_um,
                &self.accuracy.angle_urad,
                self.accuracy.axes,
            ),
        };
        if let Some(log) = log {
            let start = Duration::from_secs_f64((at_s - seconds).max(0.0));
            let len = Duration::from_secs_f64(seconds.max(0.0));
            for s in Stage::ALL {
                let h = self.interval.get(s);
                if !h.is_empty() {
                    log.write(s.tag(), h, start, len)?;
                }
            }
            if !self.accuracy.position_um.is_empty() {
                log.write(POSITION_TAG, &self.accuracy.position_um, start, len)?;
                log.write(ANGLE_TAG, &self.accuracy.angle_urad, start, len)?;
            }
            log.flush()?;
        }
        self.total.add(&self.interval);
        self.interval.reset();
        self.total_counts.add(&self.counts);
        self.counts = Counts::default();
        let _ = self.total_position_um.add(&self.accuracy.position_um);
        let _ = self.total_angle_urad.add(&self.accuracy.angle_urad);
        self.total_axes.merge(&self.accuracy.axes);
        self.accuracy.reset_histograms();
        self.run_seconds += seconds;
        Ok(summary)
    }

    /// The whole run so far (the intervals rolled).
    pub fn total(&self) -> IntervalSummary {
        IntervalSummary {
            at_s: self.run_seconds,
            seconds: self.run_seconds,
            stages: Stage::ALL
                .iter()
                .map(|s| (*s, self.total.summary(*s)))
                .collect(),
            counts: self.total_counts,
            accuracy: AccuracySummary::of(
                &self.total_position_um,
                &self.total_angle_urad,
                self.total_axes,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interval_log::parse;
    use std::time::SystemTime;

    fn pose(seq: u64, t0: u64, valid: bool, dropped: u32) -> PoseMsg {
        PoseMsg {
            frame_sequence: seq,
            capture_ns: t0,
            frame_publish_ns: t0 + 200_000,
            receive_ns: t0 + 250_000,
            estimate_start_ns: t0 + 260_000,
            estimate_end_ns: t0 + 1_260_000,
            publish_ns: t0 + 1_300_000,
            position: [0.0, 0.0, 0.5],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            valid: valid as u8,
            frames_dropped: dropped,
            ..Default::default()
        }
    }

    /// The budget is the ground station's: a frame the camera took 50 ms to deliver
    /// but the estimator turned into a pose 0.5 ms after it was sent is within a 1 ms
    /// budget; one that took 1.1 ms from being sent is over.
    #[test]
    fn the_budget_starts_when_the_frame_is_sent_not_at_its_exposure() {
        let mut t = Tally::new(1_000_000, 0);
        let t0 = 1_000_000_000;
        let late_camera = PoseMsg {
            frame_sequence: 0,
            capture_ns: t0,
            frame_publish_ns: t0 + 50_000_000,
            receive_ns: t0 + 50_050_000,
            estimate_start_ns: t0 + 50_060_000,
            estimate_end_ns: t0 + 50_450_000,
            publish_ns: t0 + 50_500_000,
            ..Default::default()
        };
        t.on_pose(&late_camera, t0 + 50_600_000);
        assert_eq!(t.counts.over_budget, 0);
        t.on_pose(&pose(1, t0 + 100_000_000, true, 0), t0 + 101_400_000);
        assert_eq!(t.counts.over_budget, 1);
    }

    #[test]
    fn an_interval_adds_up_stages_counts_drops_and_accuracy() {
        let mut t = Tally::new(1_000_000, 0);
        let mut log = IntervalLog::create(Vec::new(), SystemTime::now(), "").unwrap();
        // Frames 0..=4 seen except 2 (this monitor missed it); frame 3 corrupt.
        for seq in [0u64, 1, 3, 4] {
            t.on_frame(&FrameHeader {
                sequence: seq,
                flags: if seq == 3 { 1 } else { 0 },
                ..Default::default()
            });
        }
        // Truth for frame at t0 = 1e9: the pose is 3 mm off in z.
        t.on_reference(&ReferencePose {
            t_ns: 1_000_000_000,
            position: [0.0, 0.0, 0.503],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        });
        t.on_pose(&pose(0, 1_000_000_000, true, 0), 1_001_400_000);
        // Frame 1 skipped by the estimator (and said so); pose of 3 lost in transit.
        t.on_pose(&pose(2, 1_100_000_000, false, 1), 1_101_400_000);
        t.on_pose(&pose(4, 1_200_000_000, true, 0), 1_201_400_000);
        // The controller's command from pose 4, 1.5 ms after its frame was sent; then
        // a tick reusing that pose (not timed again).
        for at in [1_201_700_000, 1_220_000_000] {
            t.on_command(&ControlCommand {
                pose_sequence: 4,
                pose_capture_ns: 1_200_000_000,
                t_ns: at,
                ..Default::default()
            });
        }
        let s = t.roll(1.0, 1.0, Some(&mut log)).unwrap();
        let c = s.counts;
        assert_eq!(
            (c.frames, c.frames_missed_here, c.frames_corrupt),
            (4, 1, 1)
        );
        assert_eq!(
            (c.poses, c.valid_poses, c.estimator_dropped, c.poses_lost),
            (3, 2, 1, 1)
        );
        assert_eq!(c.references, 1);
        // capture->pose is 1.3 ms for all three, over the 1 ms budget.
        assert_eq!(c.over_budget, 3);
        let stage = |st: Stage| s.stages.iter().find(|(x, _)| *x == st).unwrap().1;
        assert_eq!(stage(Stage::CaptureToPose).count, 3);
        assert!((stage(Stage::Estimation).p50 as f64 - 1e6).abs() < 1e3);
        assert!((stage(Stage::PoseHop).max as f64 - 100_000.0).abs() < 100.0);
        assert_eq!(c.commands, 2);
        let own = stage(Stage::FrameToCommand);
        assert_eq!(own.count, 1);
        assert!((own.max as f64 - 1_500_000.0).abs() < 2e3, "{own:?}");
        let all = stage(Stage::CaptureToCommand);
        assert!((all.max as f64 - 1_700_000.0).abs() < 2e3, "{all:?}");
        assert_eq!(s.accuracy.scored, 1);
        assert!((s.accuracy.position_max_m - 0.003).abs() < 1e-5);
        // The pose is 3 mm BELOW its reference: the per-axis cross-check keeps the sign.
        let mean = s.accuracy.axes.mean_m();
        assert!(mean[0].abs() < 1e-12 && mean[1].abs() < 1e-12);
        assert!((mean[2] + 0.003).abs() < 1e-12, "{mean:?}");
        assert!((s.accuracy.axes.max_abs_m[2] - 0.003).abs() < 1e-12);

        // The next interval starts empty; the total keeps everything.
        let s2 = t.roll(2.0, 1.0, Some(&mut log)).unwrap();
        assert_eq!(s2.counts, Counts::default());
        assert_eq!(s2.stages[0].1.count, 0);
        let total = t.total();
        assert_eq!(total.counts.poses, 3);
        assert_eq!(total.accuracy.scored, 1);
        assert_eq!(total.seconds, 2.0);

        // The log holds the first interval's stages and errors, tagged.
        let c = parse(&log.into_inner()).unwrap();
        let est = c.merged(Some(Stage::Estimation.tag())).unwrap();
        assert_eq!(est.len(), 3);
        assert_eq!(c.merged(Some(POSITION_TAG)).unwrap().len(), 1);
        assert!(c.intervals.iter().all(|i| i.start == Duration::ZERO));
    }
}
