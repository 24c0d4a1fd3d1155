//! An [`Estimate`] as the pose message, with its stage stamps.

use estimator::{Estimate, IntegerSource};
use shm_config::{FrameHeader, IntegerSourceCode, PoseMsg};

/// Stage stamps of one frame in the estimator, monotonic ns.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stamps {
    pub receive_ns: u64,
    pub estimate_start_ns: u64,
    pub estimate_end_ns: u64,
}

fn integer_code(s: IntegerSource) -> IntegerSourceCode {
    match s {
        IntegerSource::NotUsed => IntegerSourceCode::NotUsed,
        IntegerSource::Reference => IntegerSourceCode::Reference,
        IntegerSource::SelfSeeded => IntegerSourceCode::SelfSeeded,
        IntegerSource::Tracked => IntegerSourceCode::Tracked,
    }
}

/// The message for `estimate` of the frame `header` (publish stamp still 0).
pub fn pose_msg(
    header: &FrameHeader,
    estimate: &Estimate,
    stamps: Stamps,
    frames_dropped: u64,
    had_reference: bool,
) -> PoseMsg {
    let mut m = PoseMsg {
        frame_sequence: header.sequence,
        source_index: header.source_index,
        capture_ns: header.capture_ns,
        frame_publish_ns: header.publish_ns,
        receive_ns: stamps.receive_ns,
        estimate_start_ns: stamps.estimate_start_ns,
        estimate_end_ns: stamps.estimate_end_ns,
        frames_dropped: frames_dropped.min(u32::MAX as u64) as u32,
        had_reference: had_reference as u8,
        ..Default::default()
    };
    match estimate {
        Ok(fix) => {
            let p = fix.pose.position;
            let (roll, pitch, yaw) = fix.pose.rpy();
            m.valid = 1;
            m.position = [p.x, p.y, p.z];
            m.quaternion_wxyz = fix.pose.wxyz();
            m.rpy = [roll, pitch, yaw];
            m.integer_source = integer_code(fix.integers) as u8;
            m.reacquired = fix.reacquired as u8;
            if let Some(u) = fix.uncertainty {
                m.has_sigma = 1;
                m.sigma[..3].copy_from_slice(&u.position);
                m.sigma[3..].copy_from_slice(&u.attitude);
            }
        }
        Err(reason) => m.reason = *reason as u16,
    }
    m
}
