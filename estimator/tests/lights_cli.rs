//! `estimator offline` and `estimator score` end to end on a few sample frames plus a
//! corrupt one: one row per frame in order, the corrupt frame an invalid row while the
//! run goes on, poses near truth, and the score table counting what it should.

use estimator::records::{read_poses, read_truth};
use std::path::Path;
use std::process::Command;

#[test]
fn offline_then_score() {
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/samples/flight");
    if !samples.is_dir() {
        eprintln!("skipping: ../shared/samples not found");
        return;
    }
    let dir = std::env::temp_dir().join(format!("lights-cli-{}", std::process::id()));
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for n in 0..6 {
        let name = format!("{n:06}.png");
        std::fs::copy(samples.join("frames").join(&name), frames.join(&name)).unwrap();
    }
    // Frame 6: a PNG cut short.
    let bytes = std::fs::read(samples.join("frames/000006.png")).unwrap();
    std::fs::write(frames.join("000006.png"), &bytes[..bytes.len() / 3]).unwrap();
    // Truth for those seven frames only.
    let text = std::fs::read_to_string(samples.join("truth.csv")).unwrap();
    let truth_path = dir.join("truth.csv");
    std::fs::write(
        &truth_path,
        text.lines().take(8).collect::<Vec<_>>().join("\n") + "\n",
    )
    .unwrap();

    let exe = env!("CARGO_BIN_EXE_estimator");
    let out = dir.join("lights.csv");
    let run = Command::new(exe)
        .args(["offline", "--method", "lights", "--frames"])
        .arg(&dir)
        .arg("--out")
        .arg(&out)
        .arg("--reference")
        .arg(&truth_path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("frame 6"),
        "the bad frame is reported: {stderr}"
    );
    assert!(
        stdout.contains("median") && stdout.contains("p99"),
        "{stdout}"
    );

    let rows = read_poses(&out).unwrap();
    let truth = read_truth(&truth_path).unwrap();
    assert_eq!(rows.len(), 7);
    for (k, (row, t)) in rows.iter().zip(&truth).enumerate() {
        assert_eq!(row.frame, k as u64);
        assert_eq!(row.t_ns, t.t_ns);
        if k == 6 {
            assert!(row.pose.is_none());
            assert_eq!(row.reason, Some(estimator::Reason::BadFrame));
        } else {
            let p = row.pose.expect("good sample frame has a pose");
            assert!((p.position - t.pose.position).norm() < 0.005);
        }
    }

    let score = Command::new(exe)
        .args(["score", "--truth"])
        .arg(&truth_path)
        .arg("--poses")
        .arg(&out)
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&score.stdout);
    assert!(score.status.success(), "{table}");
    assert!(table.contains("6 / 7"), "{table}");
    assert!(
        table.contains("28-51 cm") && table.contains("lights"),
        "{table}"
    );

    // A missing frames directory is a clear error, not a panic.
    let bad = Command::new(exe)
        .args(["offline", "--frames", "/nonexistent/set", "--out"])
        .arg(dir.join("x.csv"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/nonexistent/set"));
    std::fs::remove_dir_all(&dir).ok();
}
