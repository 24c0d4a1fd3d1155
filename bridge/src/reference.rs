//! What the bridge produces: a [`Reference`] (the camera in the target frame T,
//! as an outside system measured it) and a [`CarrierState`] (the moving
//! platform in the mocap world). Each carries where it came from, the sensor's
//! own clock, the caller's receive time and a quality, so a consumer can judge
//! it without knowing the wire format.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// The outside system that measured a reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Source {
    /// Vicon Tracker UDP object stream.
    Vicon,
    /// OptiTrack Motive, NatNet.
    OptiTrack,
    /// A GNSS receiver (NMEA or gpsd).
    Gps,
}

impl Source {
    /// Every source, in index order.
    pub const ALL: [Source; 3] = [Source::Vicon, Source::OptiTrack, Source::Gps];

    /// A stable name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            Source::Vicon => "vicon",
            Source::OptiTrack => "optitrack",
            Source::Gps => "gps",
        }
    }

    pub(crate) const fn index(self) -> usize {
        self as usize
    }
}

/// A UTC time of day with an optional date: GGA carries only the time, RMC and
/// gpsd the date too. Nanoseconds so no float rounding enters the stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct UtcTime {
    /// `(year, month 1-12, day 1-31)` when the message carried a date.
    pub date: Option<(i32, u8, u8)>,
    /// Nanoseconds since UTC midnight; below 86 401 s (a leap second fits).
    pub nanos_of_day: u64,
}

/// The sensor's own time of a measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorTime {
    /// Vicon's frame number (the stream has no clock; frames are at the
    /// system rate).
    ViconFrame(u32),
    /// NatNet's frame number and software timestamp (seconds since Motive
    /// started streaming).
    NatNet {
        /// The frame number.
        frame: i32,
        /// The software timestamp, seconds.
        timestamp_s: f64,
    },
    /// UTC time of the GNSS fix.
    GpsUtc(UtcTime),
}

/// The fix kind a GNSS receiver reports, from no fix to RTK fixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum FixQuality {
    /// No position.
    NoFix,
    /// Dead reckoning / estimated, manual or simulated: not a measurement.
    Estimated,
    /// 2-D fix (gpsd mode 2): the height is not measured.
    Fix2d,
    /// Autonomous 3-D fix.
    Fix3d,
    /// Differential (SBAS / DGPS) or the military PPS service.
    Differential,
    /// RTK with float ambiguities (decimetres).
    RtkFloat,
    /// RTK with fixed ambiguities (centimetres).
    RtkFixed,
}

impl FixQuality {
    /// Whether the fix measures a 3-D position a landing may use.
    pub const fn has_3d_position(self) -> bool {
        matches!(
            self,
            FixQuality::Fix3d
                | FixQuality::Differential
                | FixQuality::RtkFloat
                | FixQuality::RtkFixed
        )
    }
}

/// How much to trust a reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Quality {
    /// Motion capture.
    Mocap {
        /// The tracker's residual: NatNet mean marker error, metres (None for
        /// Vicon, whose object stream has no residual).
        residual_m: Option<f64>,
        /// Whether any body the pose depends on was reported occluded /
        /// untracked. An occluded reference should not be flown on.
        occluded: bool,
    },
    /// GNSS.
    Gps {
        /// The fix kind.
        fix: FixQuality,
        /// Horizontal dilution of precision, when reported.
        hdop: Option<f64>,
    },
}

/// The camera in the target frame T (CONVENTIONS.md), as an outside system
/// measured it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Who measured it.
    pub source: Source,
    /// The sensor's own time, when it has one.
    pub sensor_time: Option<SensorTime>,
    /// When the process received the bytes, its monotonic nanoseconds.
    pub receive_ns: u64,
    /// The camera's optical centre in T, metres.
    pub position_t: Vector3<f64>,
    /// R_TC with qw >= 0; None when the source gives position only (GPS
    /// without attitude).
    pub attitude_tc: Option<UnitQuaternion<f64>>,
    /// The camera's velocity in T, m/s, when known.
    pub velocity_t: Option<Vector3<f64>>,
    /// One-sigma position uncertainty along T's axes, metres, when known.
    pub sigma_position_m: Option<Vector3<f64>>,
    /// Quality of the measurement.
    pub quality: Quality,
}

/// The moving platform (carrier) in the mocap world (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarrierState {
    /// Who measured it.
    pub source: Source,
    /// The sensor's own time.
    pub sensor_time: Option<SensorTime>,
    /// When the process received the bytes, its monotonic nanoseconds.
    pub receive_ns: u64,
    /// The target frame T in the mocap world: `world_from_target`.
    pub pose_world: Isometry3<f64>,
    /// The carrier body's velocity in the world, m/s, filtered; None until two
    /// consecutive poses have been seen.
    pub velocity_world: Option<Vector3<f64>>,
    /// Quality of the carrier's own measurement.
    pub quality: Quality,
}

/// A unit quaternion in the conventions' sign: qw >= 0 (q and -q are the same
/// rotation; one sign makes messages comparable).
pub fn canonical_quaternion(q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_quaternion_keeps_rotation_and_makes_w_non_negative() {
        let q = UnitQuaternion::from_euler_angles(2.5, -1.0, 3.0);
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        for x in [q, neg] {
            let c = canonical_quaternion(x);
            assert!(c.w >= 0.0);
            assert!(
                (c.to_rotation_matrix().matrix() - q.to_rotation_matrix().matrix()).norm() < 1e-12
            );
        }
    }

    #[test]
    fn fix_quality_order_and_3d() {
        assert!(FixQuality::RtkFixed > FixQuality::RtkFloat);
        assert!(!FixQuality::Fix2d.has_3d_position());
        assert!(FixQuality::Fix3d.has_3d_position());
        assert!(!FixQuality::Estimated.has_3d_position());
    }
}
