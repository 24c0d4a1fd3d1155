//! The launcher's memory stays bounded however long the set runs (issue 13 item 9):
//! it used to keep every pose and reference for the summary, ~360 bytes a pose.
//!
//! Measured by poses, not by time: a looped replay as fast as possible, the
//! launcher's VmRSS read after a warm-up and again some thousands of poses later.
//! The keep-everything collector grew ~7 MB over those poses; the bound is 3 MB.

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::Duration;

use system_tests::*;

/// Poses before the first reading: the histograms allocated, the shared-memory
/// segments touched, the windows of the joins full.
const WARM_UP: usize = 3_000;
/// Poses between the two readings.
const MEASURED: usize = 20_000;
/// Allowed growth between the readings, kB.
const GROWTH_KB: u64 = 3 * 1024;

/// `field` of /proc/<pid>/status, kB.
fn status_kb(pid: u32, field: &str) -> u64 {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("/proc status");
    text.lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or_else(|| panic!("no {field} in /proc/{pid}/status"))
}

#[test]
fn the_launchers_memory_stays_flat_over_thousands_of_poses() {
    let scratch = scratch("memory");
    let rec = scratch.0.join("rec");
    make_recording(&rec, 40);
    let prefix = unique_prefix("mem");
    let cfg = write_config(
        &scratch.0,
        &prefix,
        &rec,
        "loop = true\nas_fast_as_possible = true",
    );
    let watch = PoseWatch::new(&prefix);
    let mut launcher = Command::new(binary("groundstation"))
        .args(["run", "--summary", "--config"])
        .arg(&cfg)
        .stdout(Stdio::piped())
        .spawn()
        .expect("starting groundstation");
    let pid = launcher.id();
    let mut poses = Vec::new();
    // Generous: a loaded machine is slow, never wrong.
    let limit = Duration::from_secs(900);
    let warm = watch.collect_until(&mut poses, limit, |p| p.len() >= WARM_UP);
    let before = (status_kb(pid, "VmRSS"), status_kb(pid, "RssAnon"));
    let done = warm && watch.collect_until(&mut poses, limit, |p| p.len() >= WARM_UP + MEASURED);
    let after = (status_kb(pid, "VmRSS"), status_kb(pid, "RssAnon"));
    signal(pid, libc::SIGTERM);
    let status = wait_exit(&mut launcher, Duration::from_secs(60));
    let mut summary = String::new();
    if let Some(mut out) = launcher.stdout.take() {
        let _ = out.read_to_string(&mut summary);
    }
    drop(watch);
    // The test's node outlived the set: what the set left is the test's to remove.
    shm_config::bus::remove_leftover_files(&prefix);
    eprintln!(
        "launcher {pid}: VmRSS {} -> {} kB, RssAnon {} -> {} kB over {} poses",
        before.0,
        after.0,
        before.1,
        after.1,
        poses.len().saturating_sub(WARM_UP)
    );
    assert!(done, "only {} poses arrived", poses.len());
    assert!(status.success(), "launcher: {status}");
    assert!(
        after.0 <= before.0 + GROWTH_KB,
        "VmRSS grew {} -> {} kB over {MEASURED} poses",
        before.0,
        after.0
    );
    // The summary still sums up the whole run, not a window of it.
    let counted: usize = summary
        .lines()
        .find_map(|l| l.strip_prefix("poses: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no pose count in the summary:\n{summary}"));
    assert!(
        counted >= WARM_UP + MEASURED,
        "{counted} poses in\n{summary}"
    );
    assert!(
        summary.contains("frames with a reference"),
        "no accuracy in\n{summary}"
    );
}
