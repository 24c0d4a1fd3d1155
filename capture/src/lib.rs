//! Frame sources of the ground station (modules land with issues 3 and 4).
pub mod camera; // V4L2 camera source: YUYV/MJPG -> RGB8 into the frame sample (device behind `v4l`)
pub mod foxglove; // Foxglove schemas (RawImage protobuf, PoseInFrame JSON) for MCAP files
pub mod mcap_source; // frames read back out of an MCAP recording (for replay)
pub mod record;
pub mod render; // the synthetic camera: ray-traced frames of the moire target from a pose
pub mod replay;
pub mod scenario; // scenario files: motion (hover/wander/descent/grid), fault schedule, seed
pub mod synth; // SynthSource (scenario -> frames into a caller's buffer) and recordings // frames, poses, references -> an MCAP file Foxglove opens
