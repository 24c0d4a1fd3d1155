//! The flight log as MCAP, read back by the `mcap` crate's reader and, when it is
//! installed, by Python's independent `mcap` package: every row of the log is a
//! message, in time order, with the log's values.

use capture::foxglove::PoseInFrame;
use flight::mcap_log::{
    CONTROLLER_TOPIC, POSE_STATS_TOPIC, POSE_TOPIC, TOUCHDOWN_TOPIC, TRUTH_TOPIC,
};
use flight::{
    fly, write_mcap, EstimateDelay, FlightConfig, FlightLog, ScenarioKind, TouchdownRecord,
};
use std::collections::BTreeMap;

/// A 2 s static flight with a blackout: valid and refused frames, search and acquire;
/// a touchdown record added by hand (a short flight does not land).
fn short_flight() -> FlightLog {
    let cfg = FlightConfig {
        seed: 4,
        estimate_delay: EstimateDelay::Fixed { ms: 2.0 },
        added_latency_ms: 30.0,
        blackouts_s: vec![[1.0, 1.3]],
        duration_s: Some(2.0),
        ..FlightConfig::new(ScenarioKind::Static)
    };
    let mut log = fly(&cfg, |_| {}).expect("flight runs");
    let last = *log.frames.last().expect("frames");
    log.touchdown = Some(TouchdownRecord {
        t_ns: last.t_ns + 1,
        camera: last.truth,
        on_surface: true,
        vertical_speed: 0.21,
        horizontal_speed: 0.03,
        target_in_view_throughout: false,
    });
    log
}

struct Read {
    /// topic -> (log_time, JSON)
    topics: BTreeMap<String, Vec<(u64, serde_json::Value)>>,
    metadata: BTreeMap<String, String>,
}

fn read(bytes: &[u8]) -> Read {
    let mut topics: BTreeMap<String, Vec<(u64, serde_json::Value)>> = BTreeMap::new();
    let mut last_time = 0;
    for m in mcap::MessageStream::new(bytes).expect("an MCAP file") {
        let m = m.expect("a message");
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let _: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
        assert!(m.log_time >= last_time, "messages in time order");
        last_time = m.log_time;
        let v = serde_json::from_slice(&m.data).expect("message is JSON");
        topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    let mut metadata = BTreeMap::new();
    for r in mcap::read::LinearReader::new(bytes).expect("records") {
        if let mcap::records::Record::Metadata(md) = r.expect("a record") {
            if md.name == "flight" {
                metadata = md.metadata;
            }
        }
    }
    Read { topics, metadata }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9
}

#[test]
fn every_row_of_the_log_comes_back_from_the_mcap_file() {
    let log = short_flight();
    let valid = log.frames.iter().filter(|f| f.valid()).count();
    assert!(
        valid > 0 && valid < log.frames.len(),
        "valid and refused frames: {valid}"
    );
    let dir = tempfile::tempdir().unwrap();
    let (path, counts) = write_mcap(&log, dir.path()).expect("written");
    assert_eq!(path, dir.path().join("flight.mcap"));
    let r = read(&std::fs::read(&path).unwrap());
    let n = |t: &str| r.topics.get(t).map_or(0, Vec::len);
    assert_eq!(n(TRUTH_TOPIC), log.frames.len());
    assert_eq!(n(POSE_STATS_TOPIC), log.frames.len());
    assert_eq!(n(POSE_TOPIC), valid);
    assert_eq!(n(CONTROLLER_TOPIC), log.steps.len());
    assert_eq!(n(TOUCHDOWN_TOPIC), 1);
    assert_eq!(counts.truth as usize, log.frames.len());
    assert_eq!(counts.controller as usize, log.steps.len());

    for ((t, v), f) in r.topics[TRUTH_TOPIC].iter().zip(&log.frames) {
        assert_eq!(*t, f.t_ns, "log_time is the capture time");
        let p: PoseInFrame = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(p.timestamp.ns(), f.t_ns);
        assert_eq!(p.frame_id, "target");
        let q = f.truth.wxyz();
        let o = p.pose.orientation;
        for (a, b) in [
            (p.pose.position.x, f.truth.position.x),
            (p.pose.position.y, f.truth.position.y),
            (p.pose.position.z, f.truth.position.z),
            (o.w, q[0]),
            (o.x, q[1]),
            (o.y, q[2]),
            (o.z, q[3]),
        ] {
            assert!(close(a, b), "truth {a} against the log's {b}");
        }
    }
    let flags: Vec<bool> = r.topics[POSE_STATS_TOPIC]
        .iter()
        .map(|(_, v)| v["valid"].as_bool().unwrap())
        .collect();
    assert_eq!(
        flags,
        log.frames.iter().map(|f| f.valid()).collect::<Vec<_>>()
    );
    for ((_, v), f) in r.topics[POSE_STATS_TOPIC].iter().zip(&log.frames) {
        assert_eq!(v["in_view"].as_bool(), Some(f.in_view));
        assert_eq!(v["reason"].as_str(), f.reason.map(|r| r.name()));
        let delivered = v["delivered"]["sec"].as_u64().unwrap() * 1_000_000_000
            + v["delivered"]["nsec"].as_u64().unwrap();
        assert_eq!(delivered, f.delivered_ns);
        if let Some(e) = f.estimate {
            let err = v["error"]["x"].as_f64().unwrap();
            assert!(close(err, e.position.x - f.truth.position.x));
        }
    }
    let estimates = log
        .frames
        .iter()
        .filter_map(|f| f.estimate.map(|e| (f.t_ns, e)));
    for ((t, v), (t_ns, e)) in r.topics[POSE_TOPIC].iter().zip(estimates) {
        assert_eq!(*t, t_ns);
        let p: PoseInFrame = serde_json::from_value(v.clone()).unwrap();
        assert!(close(p.pose.position.z, e.position.z));
    }
    for ((t, v), s) in r.topics[CONTROLLER_TOPIC].iter().zip(&log.steps) {
        assert_eq!(*t, s.t_ns);
        assert_eq!(v["mode"], format!("{:?}", s.mode).to_lowercase());
        assert_eq!(v["command_valid"].as_bool(), Some(s.command_valid));
        assert!(close(v["thrust_n"].as_f64().unwrap(), s.thrust_n));
        assert!(close(v["setpoint"]["z"].as_f64().unwrap(), s.setpoint.z));
        assert!(close(v["attitude"]["w"].as_f64().unwrap(), s.attitude.w));
        assert!(close(
            v["truth_velocity"]["y"].as_f64().unwrap(),
            s.truth_velocity.y
        ));
        assert_eq!(
            v["estimated_position"].is_null(),
            s.estimated_position.is_none()
        );
    }
    let td = &r.topics[TOUCHDOWN_TOPIC][0].1;
    assert_eq!(td["on_surface"], true);
    assert!(close(td["vertical_speed"].as_f64().unwrap(), 0.21));

    assert_eq!(r.metadata["scenario"], "static");
    assert_eq!(r.metadata["seed"], "4");
    assert_eq!(r.metadata["added_latency_ms"], "30");
    let cfg: FlightConfig = toml::from_str(&r.metadata["config_toml"]).expect("config TOML");
    assert_eq!(cfg, log.config);
}

/// Python's `mcap` package, written apart from the Rust crate, reads the same file.
const PY_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
counts, valid = {}, 0
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        msg = json.loads(message.data)
        if channel.topic == "/pose/stats" and msg["valid"]:
            valid += 1
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
print(json.dumps({"counts": counts, "valid": valid, "seed": meta["flight"]["seed"]}))
"#;

#[test]
fn python_mcap_reads_the_same_counts() {
    let has_module = std::process::Command::new("python3")
        .args(["-c", "import mcap.reader"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_module {
        eprintln!("SKIPPED: python3 with the `mcap` package is not installed (pip install mcap)");
        return;
    }
    let log = short_flight();
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = write_mcap(&log, dir.path()).expect("written");
    let out = std::process::Command::new("python3")
        .args(["-c", PY_READER])
        .arg(&path)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "python reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON from python");
    let c = &v["counts"];
    let frames = log.frames.len() as u64;
    let valid = log.frames.iter().filter(|f| f.valid()).count() as u64;
    assert_eq!(c[TRUTH_TOPIC].as_u64(), Some(frames));
    assert_eq!(c[POSE_STATS_TOPIC].as_u64(), Some(frames));
    assert_eq!(c[POSE_TOPIC].as_u64(), Some(valid));
    assert_eq!(c[CONTROLLER_TOPIC].as_u64(), Some(log.steps.len() as u64));
    assert_eq!(c[TOUCHDOWN_TOPIC].as_u64(), Some(1));
    assert_eq!(v["valid"].as_u64(), Some(valid));
    assert_eq!(v["seed"], "4");
}

#[test]
fn a_sweep_hands_every_seed_s_log_over_to_be_written() {
    let cfg = FlightConfig {
        estimate_delay: EstimateDelay::Fixed { ms: 2.0 },
        duration_s: Some(0.5),
        ..FlightConfig::new(ScenarioKind::Hover)
    };
    let dir = tempfile::tempdir().unwrap();
    let mut written = Vec::new();
    let report = flight::sweep_with_logs(
        &cfg,
        &[7, 8],
        |_| {},
        |log| {
            let seed_dir = dir.path().join(format!("seed-{}", log.config.seed));
            let (path, counts) = write_mcap(log, &seed_dir)?;
            written.push((
                log.config.seed,
                counts.truth as usize,
                log.frames.len(),
                path,
            ));
            Ok::<(), Box<dyn std::error::Error>>(())
        },
    );
    assert_eq!(report.expect("swept").summaries.len(), 2);
    assert_eq!(written.iter().map(|w| w.0).collect::<Vec<_>>(), [7, 8]);
    for (_, truth, frames, path) in &written {
        assert_eq!(truth, frames);
        assert!(path.is_file());
    }
}
