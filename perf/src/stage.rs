//! The pipeline's stages, and the latency of each computed from a pose's stage stamps.
//!
//! Every `PoseMsg` carries the CLOCK_MONOTONIC stamps of the frame it came from
//! (capture, frame publish, estimator receive, estimation start/end, pose publish), so a
//! single subscriber to the pose service sees the whole pipeline without touching the
//! frames. A stamp of 0 means "not set" and a stage whose end precedes its start (a
//! corrupt or foreign message) is skipped rather than recorded as a huge value.
//!
//! Two latencies end at a command, and they answer different questions:
//! - exposure -> command ([`Stage::CaptureToCommand`]): the age of the measurement
//!   the control law acts on (what its latency compensation undoes). It includes the
//!   camera's own latency ([`Stage::CaptureToPublish`]: readout and transfer of a
//!   real camera, the render of the synthetic one), which is a property of the camera;
//! - frame sent -> command ([`Stage::FrameToCommand`]): from the frame's arrival on
//!   the frame service to the command, the ground station's own share (its bar).
//!
//! Both count the first command after each new pose only: the controller's ticks in
//! between reuse the pose and would measure its age, not the loop.

use shm_config::messages::{ControlCommand, PoseMsg};

/// One measured span of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// Exposure (`capture_ns`) -> frame sample sent: the camera's own latency (a real
    /// camera's readout, transfer and conversion; the synthetic camera's render).
    CaptureToPublish,
    /// Frame sample sent -> estimator took it (the IPC hop plus the estimator's wake-up).
    PublishToReceive,
    /// Estimator took the frame -> estimation started (queueing inside the estimator).
    ReceiveToStart,
    /// Estimation start -> end (the solver itself).
    Estimation,
    /// Estimation end -> pose sample sent.
    EndToPosePublish,
    /// Source handed the frame out -> pose sent: the latency the controller sees.
    CaptureToPose,
    /// Pose sent -> this monitor received it (the pose hop; measured here).
    PoseHop,
    /// Exposure -> the controller's first command from its pose: the age of the
    /// measurement the control law acts on (camera latency included).
    CaptureToCommand,
    /// Frame sent on the frame service -> the controller's first command from its
    /// pose: the ground station's capture -> command (the camera left out).
    FrameToCommand,
}

impl Stage {
    /// Every stage, in pipeline order (the order of tables and plot legends).
    pub const ALL: [Stage; 9] = [
        Stage::CaptureToPublish,
        Stage::PublishToReceive,
        Stage::ReceiveToStart,
        Stage::Estimation,
        Stage::EndToPosePublish,
        Stage::CaptureToPose,
        Stage::PoseHop,
        Stage::CaptureToCommand,
        Stage::FrameToCommand,
    ];

    /// The tag of the stage's histograms in an interval log: no spaces, commas or '='
    /// (the HdrHistogram log syntax forbids them).
    pub fn tag(self) -> &'static str {
        match self {
            Stage::CaptureToPublish => "capture_to_publish",
            Stage::PublishToReceive => "publish_to_receive",
            Stage::ReceiveToStart => "receive_to_start",
            Stage::Estimation => "estimation",
            Stage::EndToPosePublish => "end_to_pose_publish",
            Stage::CaptureToPose => "capture_to_pose",
            Stage::PoseHop => "pose_hop",
            Stage::CaptureToCommand => "capture_to_command",
            Stage::FrameToCommand => "frame_to_command",
        }
    }

    /// The human label of the stage (tables, plot legends).
    pub fn label(self) -> &'static str {
        match self {
            Stage::CaptureToPublish => "camera exp->sent",
            Stage::PublishToReceive => "publish->receive",
            Stage::ReceiveToStart => "receive->start",
            Stage::Estimation => "estimation",
            Stage::EndToPosePublish => "end->pose publish",
            Stage::CaptureToPose => "capture->pose",
            Stage::PoseHop => "pose hop",
            Stage::CaptureToCommand => "exposure->command",
            Stage::FrameToCommand => "frame->command",
        }
    }

    /// The stage whose interval-log tag is `tag`.
    pub fn from_tag(tag: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.tag() == tag)
    }

    /// Position in [`Stage::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// `end - start` in ns when both stamps are set and in order.
pub fn span_ns(start: u64, end: u64) -> Option<u64> {
    if start == 0 || end == 0 || end < start {
        None
    } else {
        Some(end - start)
    }
}

/// The latency of every stage a pose message tells about; `received_ns` is when this
/// process took the pose off the service (for [`Stage::PoseHop`]), 0 if unknown.
pub fn pose_spans(p: &PoseMsg, received_ns: u64) -> [(Stage, Option<u64>); 7] {
    [
        (
            Stage::CaptureToPublish,
            span_ns(p.capture_ns, p.frame_publish_ns),
        ),
        (
            Stage::PublishToReceive,
            span_ns(p.frame_publish_ns, p.receive_ns),
        ),
        (
            Stage::ReceiveToStart,
            span_ns(p.receive_ns, p.estimate_start_ns),
        ),
        (
            Stage::Estimation,
            span_ns(p.estimate_start_ns, p.estimate_end_ns),
        ),
        (
            Stage::EndToPosePublish,
            span_ns(p.estimate_end_ns, p.publish_ns),
        ),
        (Stage::CaptureToPose, span_ns(p.capture_ns, p.publish_ns)),
        (Stage::PoseHop, span_ns(p.publish_ns, received_ns)),
    ]
}

/// The pose a command came from, as the monitor and the summary join them: the
/// frame it measured and when that frame was sent and exposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoseOrigin {
    pub frame_sequence: u64,
    pub capture_ns: u64,
    pub frame_publish_ns: u64,
}

/// Joins commands to the poses they came from and gives, for the first command after
/// each new pose, (exposure -> command, frame sent -> command) in ns. It remembers
/// the last [`CommandLatency::REMEMBERED`] poses (a command follows its pose within
/// a few ms; the bound keeps a monitor that runs for days small).
#[derive(Debug, Default)]
pub struct CommandLatency {
    poses: std::collections::VecDeque<PoseOrigin>,
    last_capture_ns: u64,
}

impl CommandLatency {
    pub const REMEMBERED: usize = 256;

    pub fn new() -> Self {
        Self::default()
    }

    /// A pose seen on the pose service (before the commands made from it).
    pub fn on_pose(&mut self, p: &PoseMsg) {
        if self.poses.len() == Self::REMEMBERED {
            self.poses.pop_front();
        }
        self.poses.push_back(PoseOrigin {
            frame_sequence: p.frame_sequence,
            capture_ns: p.capture_ns,
            frame_publish_ns: p.frame_publish_ns,
        });
    }

    /// A command: `None` when it reuses the pose of an earlier command (or has none);
    /// else its two latencies, the second `None` when its pose was not seen.
    pub fn on_command(&mut self, c: &ControlCommand) -> Option<(Option<u64>, Option<u64>)> {
        if c.pose_capture_ns == 0 || c.pose_capture_ns == self.last_capture_ns {
            return None;
        }
        self.last_capture_ns = c.pose_capture_ns;
        let exposure = span_ns(c.pose_capture_ns, c.t_ns);
        let sent = self
            .poses
            .iter()
            .rev()
            .find(|p| p.frame_sequence == c.pose_sequence && p.capture_ns == c.pose_capture_ns)
            .and_then(|p| span_ns(p.frame_publish_ns, c.t_ns));
        Some((exposure, sent))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_follow_the_stamps_and_skip_missing_or_reversed_ones() {
        let p = PoseMsg {
            capture_ns: 1_000,
            frame_publish_ns: 1_500,
            receive_ns: 1_600,
            estimate_start_ns: 1_700,
            estimate_end_ns: 9_700,
            publish_ns: 9_800,
            ..Default::default()
        };
        let s = pose_spans(&p, 10_000);
        assert_eq!(s[0], (Stage::CaptureToPublish, Some(500)));
        assert_eq!(s[1], (Stage::PublishToReceive, Some(100)));
        assert_eq!(s[2], (Stage::ReceiveToStart, Some(100)));
        assert_eq!(s[3], (Stage::Estimation, Some(8_000)));
        assert_eq!(s[4], (Stage::EndToPosePublish, Some(100)));
        assert_eq!(s[5], (Stage::CaptureToPose, Some(8_800)));
        assert_eq!(s[6], (Stage::PoseHop, Some(200)));

        // A frame the estimator never stamped, and a monitor clock behind the publisher.
        let q = PoseMsg { receive_ns: 0, ..p };
        let s = pose_spans(&q, 5);
        assert_eq!(s[1].1, None);
        assert_eq!(s[2].1, None);
        assert_eq!(s[6].1, None);
        assert_eq!(s[5].1, Some(8_800));
    }

    #[test]
    fn tags_round_trip_and_are_log_safe() {
        for (i, s) in Stage::ALL.into_iter().enumerate() {
            assert_eq!(s.index(), i);
            assert_eq!(Stage::from_tag(s.tag()), Some(s));
            assert!(!s.tag().contains([' ', ',', '=']));
        }
        assert_eq!(Stage::from_tag("nope"), None);
    }

    #[test]
    fn a_command_is_timed_once_from_the_exposure_and_from_the_frame_sent() {
        let mut j = CommandLatency::new();
        let pose = |seq: u64, capture: u64, sent: u64| PoseMsg {
            frame_sequence: seq,
            capture_ns: capture,
            frame_publish_ns: sent,
            ..Default::default()
        };
        let cmd = |seq: u64, capture: u64, t: u64| ControlCommand {
            pose_sequence: seq,
            pose_capture_ns: capture,
            t_ns: t,
            ..Default::default()
        };
        // No pose yet: nothing to time.
        assert_eq!(j.on_command(&cmd(0, 0, 500)), None);
        // Exposed at 1_000, rendered 25 us, sent at 26_000; command at 28_000.
        j.on_pose(&pose(7, 1_000, 26_000));
        assert_eq!(
            j.on_command(&cmd(7, 1_000, 28_000)),
            Some((Some(27_000), Some(2_000)))
        );
        // A tick reusing the same pose is not a new latency.
        assert_eq!(j.on_command(&cmd(7, 1_000, 40_000)), None);
        // A command whose pose the monitor missed: the exposure part only.
        assert_eq!(
            j.on_command(&cmd(9, 90_000, 95_000)),
            Some((Some(5_000), None))
        );
        // The pose memory is bounded and the oldest pose goes first.
        for k in 0..CommandLatency::REMEMBERED as u64 + 1 {
            j.on_pose(&pose(100 + k, 200_000 + k, 210_000 + k));
        }
        assert_eq!(
            j.on_command(&cmd(100, 200_000, 300_000)),
            Some((Some(100_000), None))
        );
        assert_eq!(
            j.on_command(&cmd(101, 200_001, 300_000)),
            Some((Some(99_999), Some(89_999)))
        );
    }
}
