//! Frame sources of the ground station (modules land with issues 3 and 4).
pub mod render;
pub mod replay;
pub mod scenario;
pub mod synth;
pub mod camera; // V4L2 camera source: YUYV/MJPG -> RGB8 into the frame sample (device behind `v4l`)
pub mod foxglove; // Foxglove schemas (RawImage protobuf, PoseInFrame JSON) for MCAP files
pub mod mcap_source; // frames read back out of an MCAP recording (for replay)
pub mod record; // frames, poses, references -> an MCAP file Foxglove opens
