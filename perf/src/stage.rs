//! The pipeline's stages, and the latency of each computed from a pose's stage stamps.
//!
//! Every `PoseMsg` carries the CLOCK_MONOTONIC stamps of the frame it came from
//! (capture, frame publish, estimator receive, estimation start/end, pose publish), so a
//! single subscriber to the pose service sees the whole pipeline without touching the
//! frames. A stamp of 0 means "not set" and a stage whose end precedes its start (a
//! corrupt or foreign message) is skipped rather than recorded as a huge value.

use shm_config::messages::PoseMsg;

/// One measured span of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// Source handed the frame out -> frame sample sent (conversion, copy into shm).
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
    /// Source handed the frame out -> the controller's command from its pose: the
    /// latency the vehicle feels (from each `ControlCommand`, not from poses).
    CaptureToCommand,
}

impl Stage {
    /// Every stage, in pipeline order (the order of tables and plot legends).
    pub const ALL: [Stage; 8] = [
        Stage::CaptureToPublish,
        Stage::PublishToReceive,
        Stage::ReceiveToStart,
        Stage::Estimation,
        Stage::EndToPosePublish,
        Stage::CaptureToPose,
        Stage::PoseHop,
        Stage::CaptureToCommand,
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
        }
    }

    /// The human label of the stage (tables, plot legends).
    pub fn label(self) -> &'static str {
        match self {
            Stage::CaptureToPublish => "capture->publish",
            Stage::PublishToReceive => "publish->receive",
            Stage::ReceiveToStart => "receive->start",
            Stage::Estimation => "estimation",
            Stage::EndToPosePublish => "end->pose publish",
            Stage::CaptureToPose => "capture->pose",
            Stage::PoseHop => "pose hop",
            Stage::CaptureToCommand => "capture->command",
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
}
