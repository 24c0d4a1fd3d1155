//! The log as MCAP (`flight.mcap`), for Foxglove: the same rows as the CSV, as topics a
//! plot panel reads directly, so a flight is inspected with the tool that also opens
//! the real-time `record`ings.
//!
//! Topics, JSON with a JSON schema each (small files, readable by any tool):
//! - `/truth`: the simulator's camera in T, `foxglove.PoseInFrame`, every frame;
//! - `/pose`: the moire estimate, same schema, valid frames only (what `record` writes);
//! - `/pose/stats`: every frame: valid flag, refusal reason, in view, frame source,
//!   delivery to the controller and the estimate's position error against truth;
//! - `/controller`: every step: mode, setpoints, commanded attitude and thrust, the
//!   command's validity, the controller's estimate and the truth it is judged by;
//! - `/touchdown`: the first contact (zero or one message).
//!
//! Every `log_time` is the simulated clock in ns (0 at the start of the flight): a
//! frame's capture time, a step's time; `/pose` and `/pose/stats` carry the frame's
//! capture time too, so estimate and truth line up, and the delivery time is a field.
//! Metadata `flight` records the configuration (scenario, seed, latency, ... and the
//! whole `FlightConfig` as TOML) and the outcome counters.

use crate::log::{FlightLog, FrameRow, StepRow, TouchdownRecord};
use capture::foxglove::{
    PoseInFrame, Quaternion, Time, Vector3, POSE_IN_FRAME, POSE_IN_FRAME_SCHEMA,
};
use capture::record::{mcap_err, to_json, RecordError};
use estimator::Pose;
use mcap::records::{MessageHeader, Metadata};
use serde::Serialize;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const TRUTH_TOPIC: &str = "/truth";
pub const POSE_TOPIC: &str = "/pose";
pub const POSE_STATS_TOPIC: &str = "/pose/stats";
pub const CONTROLLER_TOPIC: &str = "/controller";
pub const TOUCHDOWN_TOPIC: &str = "/touchdown";
/// The file `write_mcap` writes into its directory.
pub const MCAP_FILE: &str = "flight.mcap";

/// A failure to write the file: the file itself, or the MCAP and JSON encoding
/// (capture's recorder errors, which say what was being written).
#[derive(Debug, Error)]
pub enum McapLogError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Encode(#[from] RecordError),
}

/// Messages written per topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct McapCounts {
    pub truth: u64,
    pub pose: u64,
    pub pose_stats: u64,
    pub controller: u64,
    pub touchdown: u64,
}

fn vec3(v: &nalgebra::Vector3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn camera(t_ns: u64, p: &Pose) -> PoseInFrame {
    PoseInFrame::camera_in_target(t_ns, p.position.into(), p.wxyz())
}

/// One frame's validity and context, for the plot panel.
#[derive(Serialize)]
struct FrameStats {
    timestamp: Time,
    valid: bool,
    /// The estimator's refusal reason (None when valid).
    reason: Option<&'static str>,
    in_view: bool,
    source: &'static str,
    delivered: Time,
    capture_to_delivered_ms: f64,
    /// Estimate minus truth, m (None when refused).
    error: Option<Vector3>,
}

impl FrameStats {
    fn of(f: &FrameRow) -> Self {
        FrameStats {
            timestamp: Time::from_ns(f.t_ns),
            valid: f.valid(),
            reason: f.reason.map(|r| r.name()),
            in_view: f.in_view,
            source: f.source.name(),
            delivered: Time::from_ns(f.delivered_ns),
            capture_to_delivered_ms: f.delivered_ns.saturating_sub(f.t_ns) as f64 / 1e6,
            error: f.estimate.map(|e| vec3(&(e.position - f.truth.position))),
        }
    }
}

/// One controller step.
#[derive(Serialize)]
struct ControllerStep {
    timestamp: Time,
    mode: String,
    setpoint: Vector3,
    yaw_setpoint: f64,
    /// Commanded R_TB.
    attitude: Quaternion,
    thrust_n: f64,
    command_valid: bool,
    estimated_position: Option<Vector3>,
    estimated_velocity: Option<Vector3>,
    truth_position: Vector3,
    truth_velocity: Vector3,
}

impl ControllerStep {
    fn of(s: &StepRow) -> Self {
        let q = s.attitude.quaternion();
        ControllerStep {
            timestamp: Time::from_ns(s.t_ns),
            mode: format!("{:?}", s.mode).to_lowercase(),
            setpoint: vec3(&s.setpoint),
            yaw_setpoint: s.yaw_setpoint,
            attitude: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
            thrust_n: s.thrust_n,
            command_valid: s.command_valid,
            estimated_position: s.estimated_position.as_ref().map(vec3),
            estimated_velocity: s.estimated_velocity.as_ref().map(vec3),
            truth_position: vec3(&s.truth.position),
            truth_velocity: vec3(&s.truth_velocity),
        }
    }
}

/// The touchdown.
#[derive(Serialize)]
struct Touchdown {
    timestamp: Time,
    camera: capture::foxglove::Pose,
    on_surface: bool,
    vertical_speed: f64,
    horizontal_speed: f64,
    target_in_view_throughout: bool,
    /// Camera (x, y) minus the commanded point, m (z = 0).
    error: Vector3,
}

impl Touchdown {
    fn of(td: &TouchdownRecord, log: &FlightLog) -> Self {
        let e = td.camera.position.xy() - log.commanded_xy();
        Touchdown {
            timestamp: Time::from_ns(td.t_ns),
            camera: camera(td.t_ns, &td.camera).pose,
            on_surface: td.on_surface,
            vertical_speed: td.vertical_speed,
            horizontal_speed: td.horizontal_speed,
            target_in_view_throughout: td.target_in_view_throughout,
            error: Vector3 {
                x: e.x,
                y: e.y,
                z: 0.0,
            },
        }
    }
}

/// JSON-schema fragments: the schemas below are built from these, not spelled out.
fn number() -> Value {
    json!({"type": "number"})
}

fn boolean() -> Value {
    json!({"type": "boolean"})
}

fn time() -> Value {
    json!({"type": "object", "title": "time",
        "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}})
}

fn vector3(description: &str) -> Value {
    json!({"type": ["object", "null"], "description": description,
        "properties": {"x": number(), "y": number(), "z": number()}})
}

fn quaternion(description: &str) -> Value {
    json!({"type": "object", "description": description,
        "properties": {"x": number(), "y": number(), "z": number(), "w": number()}})
}

fn schema(title: &str, properties: Value) -> String {
    json!({"title": title, "type": "object", "properties": properties}).to_string()
}

fn frame_stats_schema() -> String {
    schema(
        "groundstation.FlightPoseStats",
        json!({
            "timestamp": time(),
            "valid": boolean(),
            "reason": {"type": ["string", "null"], "description": "estimator refusal reason"},
            "in_view": boolean(),
            "source": {"type": "string", "description": "good, a fault kind, blackout or unrenderable"},
            "delivered": time(),
            "capture_to_delivered_ms": number(),
            "error": vector3("estimate minus truth, m"),
        }),
    )
}

fn controller_schema() -> String {
    schema(
        "groundstation.ControllerStep",
        json!({
            "timestamp": time(),
            "mode": {"type": "string"},
            "setpoint": vector3("camera position setpoint in T, m"),
            "yaw_setpoint": number(),
            "attitude": quaternion("commanded R_TB"),
            "thrust_n": number(),
            "command_valid": boolean(),
            "estimated_position": vector3("controller's camera position in T, m"),
            "estimated_velocity": vector3("controller's camera velocity in T, m/s"),
            "truth_position": vector3("simulator's camera position in T, m"),
            "truth_velocity": vector3("simulator's camera velocity relative to T, m/s"),
        }),
    )
}

fn touchdown_schema() -> String {
    schema(
        "groundstation.Touchdown",
        json!({
            "timestamp": time(),
            "camera": {"type": "object", "properties": {
                "position": vector3("camera in T at contact, m"),
                "orientation": quaternion("R_TC at contact")}},
            "on_surface": boolean(),
            "vertical_speed": number(),
            "horizontal_speed": number(),
            "target_in_view_throughout": boolean(),
            "error": vector3("camera (x, y) minus the commanded point, m"),
        }),
    )
}

/// The `flight` metadata: the configuration a reader needs to know what was flown.
fn metadata(log: &FlightLog) -> BTreeMap<String, String> {
    let c = &log.config;
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put("scenario", c.scenario.name().to_string());
    put("seed", c.seed.to_string());
    put("faults", c.faults.to_string());
    put("added_latency_ms", c.added_latency_ms.to_string());
    put("estimate_delay", format!("{:?}", c.estimate_delay));
    put("wind", c.wind.to_string());
    put("frame_rate_hz", c.frame_rate_hz.to_string());
    put("controller_rate_hz", c.controller_rate_hz.to_string());
    put(
        "commanded",
        format!(
            "{} {} {}",
            log.commanded.x, log.commanded.y, log.commanded.z
        ),
    );
    put("lost_timeout_s", log.lost_timeout_s.to_string());
    put("flown_s", log.flown_s.to_string());
    put("carrier_refused", log.carrier_refused.to_string());
    put("setpoints_refused", log.setpoints_refused.to_string());
    put("stamps", "simulated clock ns, 0 at the start".to_string());
    put(
        "config_toml",
        toml::to_string(c).unwrap_or_else(|e| format!("(not serialisable: {e})")),
    );
    m
}

/// A row of the log in time order.
enum Row<'a> {
    Frame(&'a FrameRow),
    Step(&'a StepRow),
    Touchdown(&'a TouchdownRecord),
}

/// Frames, steps and the touchdown merged by time (stable: at one instant frames,
/// then steps, then the touchdown), so a streaming reader plays the flight in order.
fn in_time_order(log: &FlightLog) -> Vec<(u64, Row<'_>)> {
    let mut rows: Vec<(u64, Row<'_>)> = log
        .frames
        .iter()
        .map(|f| (f.t_ns, Row::Frame(f)))
        .chain(log.steps.iter().map(|s| (s.t_ns, Row::Step(s))))
        .chain(log.touchdown.iter().map(|t| (t.t_ns, Row::Touchdown(t))))
        .collect();
    rows.sort_by_key(|(t, _)| *t);
    rows
}

/// Writes the channels of one file.
struct Writer<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    buf: Vec<u8>,
    sequence: BTreeMap<u16, u32>,
}

impl<W: Write + Seek> Writer<W> {
    fn json<T: Serialize>(
        &mut self,
        channel: u16,
        t_ns: u64,
        what: &'static str,
        v: &T,
    ) -> Result<(), McapLogError> {
        to_json(what, v, &mut self.buf)?;
        let seq = self.sequence.entry(channel).or_insert(0);
        *seq = seq.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(mcap_err("writing a message"))?;
        Ok(())
    }
}

/// Writes `log` as MCAP into `out` (zstd chunks); hands back the output and the counts.
pub fn write_mcap_to<W: Write + Seek>(
    log: &FlightLog,
    out: W,
) -> Result<(W, McapCounts), McapLogError> {
    let mut mcap = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("groundstation-flight/", env!("CARGO_PKG_VERSION")))
        .create(out)
        .map_err(mcap_err("creating the file"))?;
    let no_meta = BTreeMap::new();
    let mut channel = |name: &str, schema: &str, topic: &str| -> Result<u16, RecordError> {
        let id = mcap
            .add_schema(name, "jsonschema", schema.as_bytes())
            .map_err(mcap_err("adding a schema"))?;
        mcap.add_channel(id, topic, "json", &no_meta)
            .map_err(mcap_err("adding a channel"))
    };
    let truth = channel(POSE_IN_FRAME, POSE_IN_FRAME_SCHEMA, TRUTH_TOPIC)?;
    let pose = channel(POSE_IN_FRAME, POSE_IN_FRAME_SCHEMA, POSE_TOPIC)?;
    let stats = channel(
        "groundstation.FlightPoseStats",
        &frame_stats_schema(),
        POSE_STATS_TOPIC,
    )?;
    let steps = channel(
        "groundstation.ControllerStep",
        &controller_schema(),
        CONTROLLER_TOPIC,
    )?;
    let touchdown = channel(
        "groundstation.Touchdown",
        &touchdown_schema(),
        TOUCHDOWN_TOPIC,
    )?;
    mcap.write_metadata(&Metadata {
        name: "flight".into(),
        metadata: metadata(log),
    })
    .map_err(mcap_err("writing the metadata"))?;

    let mut w = Writer {
        mcap,
        buf: Vec::with_capacity(1024),
        sequence: BTreeMap::new(),
    };
    let mut n = McapCounts::default();
    for (t, row) in in_time_order(log) {
        match row {
            Row::Frame(f) => {
                w.json(truth, t, "truth", &camera(t, &f.truth))?;
                n.truth += 1;
                if let Some(e) = &f.estimate {
                    w.json(pose, t, "pose", &camera(t, e))?;
                    n.pose += 1;
                }
                w.json(stats, t, "pose stats", &FrameStats::of(f))?;
                n.pose_stats += 1;
            }
            Row::Step(s) => {
                w.json(steps, t, "controller step", &ControllerStep::of(s))?;
                n.controller += 1;
            }
            Row::Touchdown(td) => {
                w.json(touchdown, t, "touchdown", &Touchdown::of(td, log))?;
                n.touchdown += 1;
            }
        }
    }
    w.mcap.finish().map_err(mcap_err("finishing the file"))?;
    Ok((w.mcap.into_inner(), n))
}

/// Writes `dir/flight.mcap` (the directory created if missing); returns its path and
/// the counts.
pub fn write_mcap(log: &FlightLog, dir: &Path) -> Result<(PathBuf, McapCounts), McapLogError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| McapLogError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let path = dir.join(MCAP_FILE);
    let file = std::fs::File::create(&path).map_err(io(&path))?;
    let (mut out, counts) = write_mcap_to(log, std::io::BufWriter::new(file))?;
    out.flush().map_err(io(&path))?;
    Ok((path, counts))
}
