//! The messages that cross process boundaries, laid out for shared memory.
//!
//! Every type is `#[repr(C)]`, self-contained (no pointers, no heap) and derives
//! iceoryx2's `ZeroCopySend`, so a subscriber reads the very bytes the publisher wrote.
//! Enumerations travel as plain integers (a corrupt or newer peer then yields an
//! "unknown" value instead of undefined behaviour); typed accessors decode them.
//! Times are CLOCK_MONOTONIC nanoseconds (see [`crate::clock`]); 0 means "not set".
//! Each type carries an explicit, versioned `type_name` so that a process built from
//! an incompatible layout fails to open the service instead of misreading it.

use iceoryx2::prelude::*;

/// Pixel layout of a frame's payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum PixelFormat {
    /// 8-bit R, G, B per pixel (what the estimator consumes).
    Rgb8 = 1,
    /// 8-bit B, G, R per pixel.
    Bgr8 = 2,
    /// YUYV 4:2:2 (V4L2's most common camera format), 2 bytes a pixel.
    Yuyv = 3,
    /// 8-bit grey.
    Mono8 = 4,
}

impl PixelFormat {
    /// Decodes the wire value; `None` for a value this build does not know.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Rgb8),
            2 => Some(Self::Bgr8),
            3 => Some(Self::Yuyv),
            4 => Some(Self::Mono8),
            _ => None,
        }
    }

    /// Bytes per pixel in a packed row.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Yuyv => 2,
            Self::Mono8 => 1,
        }
    }

    /// The config-file spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb8 => "rgb8",
            Self::Bgr8 => "bgr8",
            Self::Yuyv => "yuyv",
            Self::Mono8 => "mono8",
        }
    }
}

impl std::str::FromStr for PixelFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rgb8" => Ok(Self::Rgb8),
            "bgr8" => Ok(Self::Bgr8),
            "yuyv" => Ok(Self::Yuyv),
            "mono8" => Ok(Self::Mono8),
            _ => Err(format!(
                "unknown pixel format `{s}` (expected rgb8, bgr8, yuyv or mono8)"
            )),
        }
    }
}

/// Frame flag: the source could not decode this frame; the payload is empty.
pub const FRAME_FLAG_CORRUPT: u32 = 1;
/// Frame flag: the first frame after the source looped back to its start.
pub const FRAME_FLAG_LOOPED: u32 = 2;

/// User header of a frame sample; the payload is the `[u8]` image itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("groundstation::FrameHeader.v1")]
#[repr(C)]
pub struct FrameHeader {
    /// Counts every frame the source handed out (corrupt ones too), from 0; a gap
    /// seen by a subscriber is a frame the transport or the subscriber dropped.
    pub sequence: u64,
    /// The time of the frame: its exposure (middle row of a rolling shutter, as
    /// CONVENTIONS.md says), what the estimator and the controller's latency
    /// compensation use; a replay stamps the hand-out.
    pub capture_ns: u64,
    /// When the sample was sent on the frame service: the frame's arrival at the
    /// ground station. `publish_ns - capture_ns` is the camera's own latency (readout
    /// and transfer; the synthetic camera's render), not the ground station's.
    pub publish_ns: u64,
    /// Time of the frame in its recording (truth.csv `t_ns`), or `capture_ns` live.
    pub source_t_ns: u64,
    /// Index of the frame in its recording (`frame` column), or `sequence` live.
    pub source_index: u64,
    pub width: u32,
    pub height: u32,
    /// Bytes from one row to the next (>= width * bytes per pixel).
    pub stride: u32,
    /// [`PixelFormat`] as u32.
    pub pixel_format: u32,
    /// `FRAME_FLAG_*` bits.
    pub flags: u32,
    pub _reserved: u32,
}

impl FrameHeader {
    pub fn pixel_format(&self) -> Option<PixelFormat> {
        PixelFormat::from_u32(self.pixel_format)
    }

    pub fn is_corrupt(&self) -> bool {
        self.flags & FRAME_FLAG_CORRUPT != 0
    }

    /// Payload bytes the geometry implies: `stride * height`, or None on overflow
    /// or an unknown format. A consumer checks this against the slice it received.
    pub fn expected_len(&self) -> Option<usize> {
        let fmt = self.pixel_format()?;
        let row = (self.width as usize).checked_mul(fmt.bytes_per_pixel())?;
        if (self.stride as usize) < row {
            return None;
        }
        (self.stride as usize).checked_mul(self.height as usize)
    }
}

/// Where a pose's fringe integers came from (mirrors `estimator::IntegerSource`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum IntegerSourceCode {
    NotUsed = 0,
    Reference = 1,
    SelfSeeded = 2,
    Tracked = 3,
}

impl IntegerSourceCode {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::NotUsed),
            1 => Some(Self::Reference),
            2 => Some(Self::SelfSeeded),
            3 => Some(Self::Tracked),
            _ => None,
        }
    }
}

/// One estimate, with the time stamps of every stage it went through.
///
/// Exactly one is published per frame the estimator processed (valid or not), so
/// `frames_dropped` plus the count of poses accounts for every frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("groundstation::PoseMsg.v1")]
#[repr(C)]
pub struct PoseMsg {
    /// `FrameHeader::sequence` of the frame.
    pub frame_sequence: u64,
    /// `FrameHeader::source_index` of the frame.
    pub source_index: u64,
    /// Frame stage stamps copied from its header.
    pub capture_ns: u64,
    pub frame_publish_ns: u64,
    /// When the estimator took the frame off the frame service.
    pub receive_ns: u64,
    pub estimate_start_ns: u64,
    pub estimate_end_ns: u64,
    /// When this message was sent.
    pub publish_ns: u64,
    /// Camera position in the target frame, m.
    pub position: [f64; 3],
    /// R_TC as (qw, qx, qy, qz), qw >= 0.
    pub quaternion_wxyz: [f64; 4],
    /// Roll, pitch, yaw of the conventions, rad.
    pub rpy: [f64; 3],
    /// 1-sigma position (m) then attitude (rad, roll/pitch/yaw) uncertainty.
    pub sigma: [f64; 6],
    /// Frames the estimator skipped (took a newer one) since the previous pose.
    pub frames_dropped: u32,
    /// `estimator::Reason` as u16 when `valid == 0`, else 0.
    pub reason: u16,
    /// 1 when the frame gave a pose, 0 otherwise.
    pub valid: u8,
    /// [`IntegerSourceCode`] as u8.
    pub integer_source: u8,
    /// 1 when this frame re-acquired the target after a loss.
    pub reacquired: u8,
    /// 1 when `sigma` holds an uncertainty.
    pub has_sigma: u8,
    /// 1 when a reference pose was handed to the estimator for this frame.
    pub had_reference: u8,
    pub _reserved: [u8; 5],
}

impl PoseMsg {
    pub fn is_valid(&self) -> bool {
        self.valid != 0
    }

    /// Capture to pose publication, ns (saturating: 0 if the clocks disagree).
    pub fn capture_to_pose_ns(&self) -> u64 {
        self.publish_ns.saturating_sub(self.capture_ns)
    }
}

/// Who measured a reference pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ReferenceSource {
    Vicon = 1,
    Optitrack = 2,
    Gps = 3,
    /// The known pose of a recorded or rendered frame.
    Truth = 4,
}

impl ReferenceSource {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Vicon),
            2 => Some(Self::Optitrack),
            3 => Some(Self::Gps),
            4 => Some(Self::Truth),
            _ => None,
        }
    }
}

/// Reference flag: position only (GPS without attitude): `quaternion_wxyz` is not set.
pub const REF_POSITION_ONLY: u32 = 1;
/// Reference flag: `velocity` holds a velocity (m/s, in the frame of `position`).
pub const REF_HAS_VELOCITY: u32 = 2;
/// Reference flag: `sigma` holds a 1-sigma uncertainty.
pub const REF_HAS_SIGMA: u32 = 4;
/// Reference flag: some markers of a tracked body were occluded (mocap).
pub const REF_OCCLUDED: u32 = 8;

/// An external measurement of the camera pose in the target frame (motion capture,
/// GPS, or the truth of a recording), used to seed the fringe integers and, by the
/// controller, where the target is not in view. On the carrier service the same
/// layout carries the target's own pose and velocity in the mocap world.
///
/// The flags default to 0, which means "a full pose, nothing else": a truth pose of a
/// recording needs no flag at all.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("groundstation::ReferencePose.v2")]
#[repr(C)]
pub struct ReferencePose {
    /// Counts the references of this publisher.
    pub sequence: u64,
    /// When the pose held (monotonic ns; for truth, the frame's `capture_ns`).
    pub t_ns: u64,
    /// The sensor's own time of the measurement (Vicon frame number times its period,
    /// NatNet timestamp, GPS time of fix, ns), 0 when it has none.
    pub sensor_t_ns: u64,
    /// When the bridge received the datagram or sentence (monotonic ns), 0 if unknown.
    pub receive_ns: u64,
    /// When it was published.
    pub publish_ns: u64,
    pub position: [f64; 3],
    /// R_TC as (qw, qx, qy, qz), unless [`REF_POSITION_ONLY`].
    pub quaternion_wxyz: [f64; 4],
    /// m/s, with [`REF_HAS_VELOCITY`].
    pub velocity: [f64; 3],
    /// 1-sigma position (m) then attitude (rad) uncertainty, with [`REF_HAS_SIGMA`].
    pub sigma: [f64; 6],
    /// [`ReferenceSource`] as u32.
    pub source: u32,
    /// `REF_*` bits.
    pub flags: u32,
    /// GPS fix quality as NMEA GGA gives it (1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK
    /// float); 0 for motion capture and truth.
    pub fix: u32,
    /// Mocap: mean marker residual, m. GPS: HDOP. 0 when unknown.
    pub residual: f32,
}

impl ReferencePose {
    pub fn source(&self) -> Option<ReferenceSource> {
        ReferenceSource::from_u32(self.source)
    }

    /// True when the reference carries an attitude (not [`REF_POSITION_ONLY`]).
    pub fn has_attitude(&self) -> bool {
        self.flags & REF_POSITION_ONLY == 0
    }

    /// The velocity, when the reference carries one.
    pub fn velocity(&self) -> Option<[f64; 3]> {
        (self.flags & REF_HAS_VELOCITY != 0).then_some(self.velocity)
    }

    /// The uncertainty, when the reference carries one.
    pub fn sigma(&self) -> Option<[f64; 6]> {
        (self.flags & REF_HAS_SIGMA != 0).then_some(self.sigma)
    }
}

/// The mode the landing controller is in (what a [`ControlCommand`] was made for).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ControlMode {
    /// Motors off / no command yet.
    Idle = 0,
    /// Flying to the reference waypoint: the target is not in view yet.
    Search = 1,
    /// The target is in view; waiting for enough consecutive valid poses.
    Acquire = 2,
    /// Holding the setpoint above the target.
    Hover = 3,
    /// Descending towards the landing surface.
    Descend = 4,
    /// Contact with the surface detected; thrust being cut.
    Touchdown = 5,
    /// The target was lost: holding on the reference (or level), never descending.
    Hold = 6,
    /// The target stayed lost: climbing to find it again.
    Climb = 7,
    /// Landed and disarmed.
    Disarmed = 8,
}

impl ControlMode {
    pub const ALL: [ControlMode; 9] = [
        Self::Idle,
        Self::Search,
        Self::Acquire,
        Self::Hover,
        Self::Descend,
        Self::Touchdown,
        Self::Hold,
        Self::Climb,
        Self::Disarmed,
    ];

    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.get(v as usize).copied()
    }

    /// The name logs and summaries print.
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Search => "search",
            Self::Acquire => "acquire",
            Self::Hover => "hover",
            Self::Descend => "descend",
            Self::Touchdown => "touchdown",
            Self::Hold => "hold",
            Self::Climb => "climb",
            Self::Disarmed => "disarmed",
        }
    }
}

/// Command flag: the controller had a state estimate it trusts (a valid pose or a
/// fresh reference) when it made this command.
pub const CMD_STATE_VALID: u32 = 1;

/// A command of the landing controller: the attitude and collective thrust an
/// autopilot's inner loop tracks (MAVLink SET_ATTITUDE_TARGET), with the setpoints it
/// came from. Target-frame axes, SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("groundstation::ControlCommand.v2")]
#[repr(C)]
pub struct ControlCommand {
    pub sequence: u64,
    /// When the command was computed.
    pub t_ns: u64,
    /// `PoseMsg::frame_sequence` of the newest pose the command used.
    pub pose_sequence: u64,
    /// `PoseMsg::capture_ns` of that pose: `t_ns - pose_capture_ns` is exposure to
    /// command, the age of the measurement the loop acts on (camera included); the
    /// ground station's own capture -> command starts at the pose's
    /// `frame_publish_ns` instead (joined by `pose_sequence`, see perf's stage).
    pub pose_capture_ns: u64,
    /// When the command was sent.
    pub publish_ns: u64,
    /// Camera position setpoint in T, m.
    pub position_setpoint: [f64; 3],
    /// m/s.
    pub velocity_setpoint: [f64; 3],
    /// Desired body attitude R_TB (body FLU in target axes) as (qw, qx, qy, qz).
    pub attitude_wxyz: [f64; 4],
    /// Camera yaw setpoint of the conventions, rad.
    pub yaw_setpoint: f64,
    /// Collective thrust, N.
    pub thrust: f64,
    /// [`ControlMode`] as u32.
    pub mode: u32,
    /// `CMD_*` bits.
    pub flags: u32,
}

impl ControlCommand {
    pub fn mode(&self) -> Option<ControlMode> {
        ControlMode::from_u32(self.mode)
    }

    /// Capture of the pose it came from to this command, ns (0 without a pose).
    pub fn capture_to_command_ns(&self) -> u64 {
        if self.pose_capture_ns == 0 {
            return 0;
        }
        self.t_ns.saturating_sub(self.pose_capture_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_round_trip_and_reject_unknown_values() {
        for f in [
            PixelFormat::Rgb8,
            PixelFormat::Bgr8,
            PixelFormat::Yuyv,
            PixelFormat::Mono8,
        ] {
            assert_eq!(PixelFormat::from_u32(f as u32), Some(f));
            assert_eq!(f.name().parse::<PixelFormat>(), Ok(f));
        }
        assert_eq!(PixelFormat::from_u32(0), None);
        assert!("rgb".parse::<PixelFormat>().is_err());
        assert_eq!(ReferenceSource::from_u32(4), Some(ReferenceSource::Truth));
        assert_eq!(ReferenceSource::from_u32(9), None);
        assert_eq!(ControlMode::from_u32(9), None);
        for m in ControlMode::ALL {
            assert_eq!(ControlMode::from_u32(m as u32), Some(m));
        }
        assert_eq!(
            IntegerSourceCode::from_u8(3),
            Some(IntegerSourceCode::Tracked)
        );
    }

    #[test]
    fn frame_geometry_checks_stride_and_overflow() {
        let mut h = FrameHeader {
            width: 640,
            height: 480,
            stride: 1920,
            pixel_format: PixelFormat::Rgb8 as u32,
            ..Default::default()
        };
        assert_eq!(h.expected_len(), Some(640 * 480 * 3));
        h.stride = 1000; // shorter than a row
        assert_eq!(h.expected_len(), None);
        h.stride = u32::MAX;
        h.height = u32::MAX;
        assert!(h.expected_len().is_some() || cfg!(target_pointer_width = "32"));
        h.pixel_format = 77;
        assert_eq!(h.expected_len(), None);
    }

    #[test]
    fn layouts_have_no_hidden_padding() {
        // The wire layout is the field list: a hidden hole would differ between
        // compilers of other languages reading the same service.
        assert_eq!(std::mem::size_of::<FrameHeader>(), 5 * 8 + 6 * 4);
        assert_eq!(
            std::mem::size_of::<PoseMsg>(),
            8 * 8 + 16 * 8 + 4 + 2 + 5 + 5
        );
        assert_eq!(
            std::mem::size_of::<ReferencePose>(),
            5 * 8 + (3 + 4 + 3 + 6) * 8 + 4 * 4
        );
        assert_eq!(
            std::mem::size_of::<ControlCommand>(),
            5 * 8 + (3 + 3 + 4 + 2) * 8 + 8
        );
    }
}
