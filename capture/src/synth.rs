//! The synthetic camera as a frame source, and recordings in the samples' format.
//!
//! [`SynthSource`] turns a [`Scenario`] into frames: each call of
//! [`SynthSource::next_frame`] renders the next frame straight into the caller's
//! buffer (a loaned shared-memory slice, a `Vec`, ...) and returns its
//! [`FrameInfo`]: index, timestamp at the scenario's rate, fault kind and the true
//! camera pose (the truth a reference service publishes). It does not pace itself:
//! the caller sleeps to `t_ns` if it wants real time.
//!
//! ```no_run
//! use capture::scenario::Scenario;
//! use capture::synth::SynthSource;
//! let scenario = Scenario::load("capture/scenarios/hover.toml").unwrap();
//! let mut source = SynthSource::new(scenario).unwrap();
//! let mut buf = vec![0u8; source.frame_bytes()];
//! let info = source.next_frame(&mut buf).unwrap();
//! println!("frame {} at {} ns: {} {:?}", info.frame, info.t_ns, info.kind, info.pose);
//! ```
//!
//! Poses may instead come from outside, one per frame (a simulated vehicle feeding
//! poses over shared memory): [`SynthSource::with_pose_feed`] takes a closure
//! `(frame, t_ns) -> Option<Pose>`, or call [`SynthSource::next_frame_at`] with the
//! pose. Faults still follow the scenario's schedule. [`crate::live`] publishes a
//! source live on the frame service, pose feed included.
//!
//! A scenario whose `[shutter]` is not global (a rolling shutter, an exposure) is
//! rendered from the motion within each frame ([`Renderer::render_moving_into`]):
//! the scenario's own motion when the frame's pose is the scenario's, else the pose
//! given carried on at the velocity since the previous frame's ([`Carried`]): a
//! vehicle's pose says where it is, not how it moves. [`FrameInfo::pose`] is the
//! pose at the frame's time, the middle row's, as the conventions define truth.
//!
//! [`record`] writes `DIR/frames/NNNNNN.png` and `DIR/truth.csv` exactly as in
//! `shared/samples` (header `frame,t_ns,kind,x,y,z,qw,qx,qy,qz,roll,pitch,yaw`);
//! [`record_to`] can also (or instead) write an MCAP file for Foxglove.

use crate::render::{Fault, FrameKind, RenderError, Renderer};
use crate::scenario::{FaultSchedule, Scenario};
use estimator::Pose;
use nalgebra::{UnitQuaternion, Vector3};
use std::io::Write;
use std::path::{Path, PathBuf};

/// What a rendered frame shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameInfo {
    pub frame: u64,
    /// ns since the first frame, at the scenario's rate.
    pub t_ns: u64,
    pub kind: FrameKind,
    /// The true camera pose in the target frame.
    pub pose: Pose,
}

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("frame {frame}: the pose feed gave no pose")]
    NoPose { frame: u64 },
    /// A camera following a vehicle refused the vehicle's newest pose as the frame's
    /// exposure (too old, unstamped, or on another clock).
    #[error("frame {frame}: {why}")]
    VehiclePose { frame: u64, why: String },
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode {path}: {message}")]
    Png { path: PathBuf, message: String },
    #[error("cannot record MCAP {path}: {message}")]
    Mcap { path: PathBuf, message: String },
}

/// A per-frame pose supplier: `(frame, t_ns) -> pose`.
pub type PoseFeed = Box<dyn FnMut(u64, u64) -> Option<Pose> + Send>;

/// Frames of a scenario, rendered on demand.
pub struct SynthSource {
    renderer: Renderer,
    scenario: Scenario,
    schedule: FaultSchedule,
    feed: Option<PoseFeed>,
    next: u64,
    /// The previous frame's pose, to carry an outside pose through its frame.
    last: Option<(u64, Pose)>,
}

impl SynthSource {
    /// Builds the renderer for the scenario's camera and target (undistorts the ray
    /// table: a fraction of a second).
    pub fn new(scenario: Scenario) -> Result<SynthSource, SynthError> {
        let renderer = Renderer::new(
            scenario.camera.clone(),
            scenario.target.clone(),
            scenario.render,
        )?;
        Ok(SynthSource {
            schedule: scenario.schedule(),
            renderer,
            scenario,
            feed: None,
            next: 0,
            last: None,
        })
    }

    /// Takes each frame's pose from `feed` instead of the scenario's motion.
    pub fn with_pose_feed(
        mut self,
        feed: impl FnMut(u64, u64) -> Option<Pose> + Send + 'static,
    ) -> SynthSource {
        self.feed = Some(Box::new(feed));
        self
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }
    pub fn width(&self) -> u32 {
        self.scenario.camera.width()
    }
    pub fn height(&self) -> u32 {
        self.scenario.camera.height()
    }
    /// Bytes of one packed RGB8 frame.
    pub fn frame_bytes(&self) -> usize {
        self.renderer.frame_bytes()
    }
    /// Frames per second.
    pub fn rate(&self) -> f64 {
        self.scenario.rate
    }
    /// Index of the frame the next call renders.
    pub fn position(&self) -> u64 {
        self.next
    }

    /// Renders the next frame into `out` (`frame_bytes()` long).
    pub fn next_frame(&mut self, out: &mut [u8]) -> Result<FrameInfo, SynthError> {
        let pose = self.next_pose()?;
        self.next_frame_at(&pose, out)
    }

    /// The pose of the next frame (from the pose feed, else the scenario's motion),
    /// without rendering it: a publisher knows the truth before the pixels. When the
    /// feed gives none, the frame is consumed (counter, clock and fault schedule
    /// advance) and [`SynthError::NoPose`] returned.
    pub fn next_pose(&mut self) -> Result<Pose, SynthError> {
        let frame = self.next;
        let t_ns = self.scenario.t_ns(frame);
        let pose = match &mut self.feed {
            Some(feed) => feed(frame, t_ns),
            None => Some(self.scenario.pose(frame)),
        };
        pose.ok_or_else(|| {
            // Keep the schedule in step with the frame count.
            self.schedule.next_kind();
            self.next += 1;
            SynthError::NoPose { frame }
        })
    }

    /// Starts the scenario again at its first frame (same poses, faults and noise).
    pub fn rewind(&mut self) {
        self.next = 0;
        self.last = None;
        self.schedule = self.scenario.schedule();
    }

    /// Renders the next frame seen from `pose` (an external pose for this frame).
    /// The frame counter, the clock and the fault schedule advance even when the pose
    /// is refused.
    pub fn next_frame_at(&mut self, pose: &Pose, out: &mut [u8]) -> Result<FrameInfo, SynthError> {
        let frame = self.next;
        self.next += 1;
        let t_ns = self.scenario.t_ns(frame);
        let kind = self.schedule.next_kind();
        let mut rng = self.schedule.parameter_rng(frame);
        let fault: Fault = self.renderer.draw_fault(kind, pose, &mut rng)?;
        let seed = self.scenario.seed ^ frame.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let last = self.last.replace((frame, *pose));
        let (scenario, shutter) = (&self.scenario, self.scenario.shutter);
        set_exposure(&mut self.renderer, scenario, frame);
        if !shutter.needs_motion() {
            self.renderer.render_into(pose, &fault, seed, out)?;
        } else if self.feed.is_none() && *pose == scenario.pose(frame) {
            let pose_at = |dt: f64| scenario.pose_at(frame, dt);
            self.renderer
                .render_moving_into(&pose_at, &shutter, &fault, seed, out)?;
        } else {
            let carried = Carried::new(pose, last, frame, scenario.rate);
            let pose_at = |dt: f64| carried.at(dt);
            self.renderer
                .render_moving_into(&pose_at, &shutter, &fault, seed, out)?;
        }
        Ok(FrameInfo {
            frame,
            t_ns,
            kind,
            pose: *pose,
        })
    }
}

/// Gives the renderer frame `frame`'s exposure gains, each row's at its own time
/// through the scenario's shutter (every row at the frame's time through a global
/// one), or none.
fn set_exposure(renderer: &mut Renderer, scenario: &Scenario, frame: u64) {
    let Some(e) = &scenario.exposure else {
        renderer.set_exposure(None);
        return;
    };
    let (t, shutter) = (scenario.t_ns(frame) as f64 * 1e-9, scenario.shutter);
    let h = scenario.camera.height() as usize;
    let level = e.auto_level(scenario.seed, frame);
    let gain = |row: usize| {
        let t_row = t + shutter.row_offset_s(row as f64, h);
        e.row_gain(level, t_row, shutter.exposure_s)
    };
    renderer.set_exposure(Some(&gain));
}

/// An outside pose carried through its frame at constant linear and angular
/// velocity, those from the previous frame's pose to this one: what a rolling or
/// blurred frame needs when only one pose a frame is known.
///
/// Without a previous pose one or two frames back, or after a jump no vehicle makes
/// in that time (over 20 m/s or 20 rad/s: a reset, not motion), the camera is taken
/// as still during the frame.
#[derive(Debug, Clone, Copy)]
pub struct Carried {
    pose: Pose,
    velocity: Vector3<f64>,
    /// Angular velocity in the camera frame, rad/s.
    spin: Vector3<f64>,
}

impl Carried {
    /// `pose` is frame `frame`'s, `previous` the last pose before it and its frame,
    /// `rate` the frame rate (frames/s).
    pub fn new(pose: &Pose, previous: Option<(u64, Pose)>, frame: u64, rate: f64) -> Carried {
        let still = Carried {
            pose: *pose,
            velocity: Vector3::zeros(),
            spin: Vector3::zeros(),
        };
        let Some((before, prev)) = previous else {
            return still;
        };
        let gap = frame.wrapping_sub(before);
        if !(1..=2).contains(&gap) || !prev.is_finite() || !pose.is_finite() || rate <= 0.0 {
            return still;
        }
        let dt = gap as f64 / rate;
        let velocity = (pose.position - prev.position) / dt;
        let spin = (prev.rotation.inverse() * pose.rotation).scaled_axis() / dt;
        let sane = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite()) && v.norm() <= 20.0;
        if !(sane(&velocity) && sane(&spin)) {
            return still;
        }
        Carried {
            pose: *pose,
            velocity,
            spin,
        }
    }

    /// The pose `dt` s from the frame's time.
    pub fn at(&self, dt: f64) -> Pose {
        Pose::new(
            self.pose.position + self.velocity * dt,
            self.pose.rotation * UnitQuaternion::from_scaled_axis(self.spin * dt),
        )
    }
}

/// Parses `x,y,z,roll,pitch,yaw` (m, rad; the conventions' angles) into a pose.
pub fn parse_pose(text: &str) -> Result<Pose, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{text}`: {e}; expected x,y,z,roll,pitch,yaw"))?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "`{text}`: expected six finite numbers x,y,z,roll,pitch,yaw (m, rad)"
        ));
    }
    let p = nalgebra::Vector3::new(v[0], v[1], v[2]);
    Ok(Pose::from_rpy(p, v[3], v[4], v[5]))
}

/// The header of truth.csv.
pub use estimator::records::TRUTH_HEADER;

/// One truth.csv row (no newline), with the samples' precision: 6 decimals for
/// positions (m), 8 for the quaternion and the angles (rad); qw >= 0.
pub fn truth_row(info: &FrameInfo) -> String {
    estimator::records::TruthRow {
        frame: info.frame,
        t_ns: info.t_ns,
        kind: info.kind,
        pose: info.pose,
    }
    .csv_line()
}

/// Writes a packed RGB8 buffer as an 8-bit RGB PNG.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), SynthError> {
    let io = |source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    };
    let png_err = |e: png::EncodingError| SynthError::Png {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    let mut writer = enc.write_header().map_err(png_err)?;
    writer.write_image_data(rgb).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// What a recording holds.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordSummary {
    pub frames: u64,
    /// Frames per kind, in [`FrameKind::ALL`] order.
    pub kinds: [u64; 5],
}

impl RecordSummary {
    /// `good 180, snow 20`: the kinds present, in [`FrameKind::ALL`] order.
    pub fn kinds_text(&self) -> String {
        let kinds: Vec<String> = FrameKind::ALL
            .iter()
            .zip(self.kinds)
            .filter(|(_, c)| *c > 0)
            .map(|(k, c)| format!("{k} {c}"))
            .collect();
        kinds.join(", ")
    }
}

/// What a scenario holds, for `synth check`: length, rate, seed, camera, target,
/// frames per kind and the height range.
pub fn describe(s: &Scenario) -> String {
    let mut out = format!(
        "{}: {} frames at {} frames/s ({:.2} s), seed {}, camera {}x{}, target {}\n",
        s.name,
        s.frames,
        s.rate,
        s.frames as f64 / s.rate,
        s.seed,
        s.camera.width(),
        s.camera.height(),
        s.target.name
    );
    for (k, c) in FrameKind::ALL.iter().zip(s.kind_counts()) {
        out += &format!("  {k:8} {c}\n");
    }
    let (lo, hi) = s.height_range();
    out += &format!("  height {lo:.3} .. {hi:.3} m\n");
    out += &format!("  shutter {}\n", s.shutter);
    out
}

/// Records `frames` frames of `source` into `dir` (created if missing): PNGs under
/// `dir/frames/` and `dir/truth.csv`. `progress` is called after each frame.
pub fn record(
    source: &mut SynthSource,
    dir: &Path,
    frames: u64,
    progress: impl FnMut(&FrameInfo),
) -> Result<RecordSummary, SynthError> {
    record_to(source, Some(dir), None, frames, progress)
}

/// Where a recording goes: a samples-style directory, an MCAP file, or both.
/// The MCAP file holds `/camera/image` (foxglove.RawImage, rgb8) and `/reference`
/// (the truth, foxglove.PoseInFrame), stamped with the frames' `t_ns`, written by
/// the recorder of [`crate::record`] so Foxglove and the MCAP replay read it.
pub fn record_to(
    source: &mut SynthSource,
    dir: Option<&Path>,
    mcap: Option<&Path>,
    frames: u64,
    mut progress: impl FnMut(&FrameInfo),
) -> Result<RecordSummary, SynthError> {
    let mut samples = dir.map(SamplesWriter::create).transpose()?;
    let mut mcap = mcap.map(McapWriter::create).transpose()?;
    let mut buf = vec![0u8; source.frame_bytes()];
    let mut summary = RecordSummary::default();
    for _ in 0..frames {
        let info = source.next_frame(&mut buf)?;
        if let Some(w) = &mut samples {
            w.write(&info, source.width(), source.height(), &buf)?;
        }
        if let Some(m) = &mut mcap {
            m.write(&info, source.width(), source.height(), &buf)?;
        }
        summary.frames += 1;
        summary.kinds[FrameKind::ALL
            .iter()
            .position(|k| *k == info.kind)
            .unwrap_or(0)] += 1;
        progress(&info);
    }
    if let Some(w) = samples {
        w.finish()?;
    }
    if let Some(m) = mcap {
        m.finish()?;
    }
    Ok(summary)
}

/// `DIR/frames/NNNNNN.png` and `DIR/truth.csv`.
struct SamplesWriter {
    frames_dir: PathBuf,
    truth_path: PathBuf,
    truth: std::io::BufWriter<std::fs::File>,
}

impl SamplesWriter {
    fn create(dir: &Path) -> Result<SamplesWriter, SynthError> {
        let frames_dir = dir.join("frames");
        std::fs::create_dir_all(&frames_dir).map_err(|source| SynthError::Io {
            path: frames_dir.clone(),
            source,
        })?;
        let truth_path = dir.join("truth.csv");
        let io = |source| SynthError::Io {
            path: truth_path.clone(),
            source,
        };
        let mut truth = std::io::BufWriter::new(std::fs::File::create(&truth_path).map_err(io)?);
        writeln!(truth, "{TRUTH_HEADER}").map_err(io)?;
        Ok(SamplesWriter {
            frames_dir,
            truth_path,
            truth,
        })
    }

    fn io(&self, source: std::io::Error) -> SynthError {
        SynthError::Io {
            path: self.truth_path.clone(),
            source,
        }
    }

    fn write(&mut self, info: &FrameInfo, w: u32, h: u32, rgb: &[u8]) -> Result<(), SynthError> {
        let png = self.frames_dir.join(format!("{:06}.png", info.frame));
        write_png(&png, w, h, rgb)?;
        writeln!(self.truth, "{}", truth_row(info)).map_err(|e| self.io(e))
    }

    fn finish(mut self) -> Result<(), SynthError> {
        self.truth.flush().map_err(|e| self.io(e))
    }
}

/// Frames and truth into an MCAP file.
struct McapWriter {
    path: PathBuf,
    rec: crate::record::Recorder<std::io::BufWriter<std::fs::File>>,
}

impl McapWriter {
    fn create(path: &Path) -> Result<McapWriter, SynthError> {
        let file = std::fs::File::create(path).map_err(|source| SynthError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        // Stamps are the recording's t_ns (from 0), not a clock: no wall offset.
        let rec = crate::record::Recorder::new(
            std::io::BufWriter::new(file),
            crate::record::Compression::Lz4,
            0,
        )
        .map_err(|e| SynthError::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(McapWriter {
            path: path.to_path_buf(),
            rec,
        })
    }

    fn err(&self, e: crate::record::RecordError) -> SynthError {
        SynthError::Mcap {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    fn write(&mut self, info: &FrameInfo, w: u32, h: u32, rgb: &[u8]) -> Result<(), SynthError> {
        use shm_config::messages::{FrameHeader, PixelFormat, ReferencePose, ReferenceSource};
        let header = FrameHeader {
            sequence: info.frame,
            capture_ns: info.t_ns,
            publish_ns: info.t_ns,
            source_t_ns: info.t_ns,
            source_index: info.frame,
            width: w,
            height: h,
            stride: 3 * w,
            pixel_format: PixelFormat::Rgb8 as u32,
            ..FrameHeader::default()
        };
        self.rec
            .write_frame(&header, rgb, info.t_ns)
            .map_err(|e| self.err(e))?;
        let p = info.pose.position;
        let truth = ReferencePose {
            sequence: info.frame,
            t_ns: info.t_ns,
            publish_ns: info.t_ns,
            position: [p.x, p.y, p.z],
            quaternion_wxyz: info.pose.wxyz(),
            source: ReferenceSource::Truth as u32,
            ..ReferencePose::default()
        };
        self.rec
            .write_reference(&truth, info.t_ns)
            .map_err(|e| self.err(e))
    }

    fn finish(self) -> Result<(), SynthError> {
        let path = self.path.clone();
        let (_, mut out) = self.rec.finish().map_err(|e| SynthError::Mcap {
            path: path.clone(),
            message: e.to_string(),
        })?;
        out.flush()
            .map_err(|source| SynthError::Io { path, source })
    }
}
