//! Frame sources of the ground station: the synthetic camera (live and recorded),
//! recorded-frame replay (PNG directories, MCAP), V4L2 capture, MCAP recording.
pub mod camera; // V4L2 camera source: YUYV/MJPG -> RGB8 into the frame sample (device behind `v4l`)
pub mod foxglove; // Foxglove schemas (RawImage protobuf, PoseInFrame JSON) for MCAP files
pub mod live; // `synth live`: the synthetic camera rendering into loaned frame samples, paced, with truth
pub mod mcap_source; // frames and poses read back out of an MCAP recording (for replay)
pub mod record; // frames, poses, references, commands -> an MCAP file Foxglove opens
pub mod record_command; // the controller's ControlCommand as the recorder's /command JSON
pub mod record_recover; // `record --recover`: a valid MCAP out of a killed or damaged recording
pub mod render; // the synthetic camera: ray-traced frames of the moire target from a pose
pub mod replay; // recordings (PNG directory, MCAP) replayed onto the frame service
pub mod scenario; // scenario files: motion (hover/wander/descent/grid), fault schedule, seed
pub mod shipped; // the scenarios of capture/scenarios/ built in, by name
pub mod synth; // SynthSource (scenario -> frames into a caller's buffer) and recordings
