//! A subscriber that never reads must not block the frame source: the source
//! finishes its recording, and the stalled queue holds only the newest frames.

use std::process::Command;
use std::time::Duration;

use shm_config::bus::{leftover_files, remove_leftover_files, Bus};
use shm_config::ServiceLimits;
use system_tests::*;

#[test]
fn slow_subscriber_never_blocks_the_publisher() {
    let scratch = Scratch::new("slow");
    let rec = scratch.0.join("rec");
    make_recording(&rec, 6);
    let prefix = unique_prefix("slow");
    let limits = ServiceLimits::default();
    let bus = Bus::new(&prefix, &limits, "stalled").unwrap();
    let frames = bus.frames().unwrap();
    let stalled = bus.frame_subscriber(&frames).unwrap();
    let total = 40u64;
    let mut replay = Command::new(binary("replay"))
        .arg("--dir")
        .arg(&rec)
        .args(["--prefix", prefix.as_str(), "--fps", "400", "--loop"])
        .args(["--max-frames", &total.to_string()])
        .spawn()
        .unwrap();
    let status = wait_exit(&mut replay, Duration::from_secs(60));
    assert!(status.success(), "replay: {status}");
    // The queue kept the newest `frame_subscriber_buffer` frames, oldest overwritten.
    let mut got = Vec::new();
    while let Some(s) = stalled.receive().unwrap() {
        got.push(s.user_header().sequence);
    }
    let keep = limits.frame_subscriber_buffer as u64;
    let want: Vec<u64> = (total - keep..total).collect();
    assert_eq!(got, want);
    drop((stalled, frames, bus));
    remove_leftover_files(&prefix);
    assert!(leftover_files(&prefix).is_empty());
}
