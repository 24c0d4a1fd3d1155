//! A subscriber that never reads must not block the frame source: while it sits on
//! a full queue, another subscriber keeps receiving every new frame, and the stalled
//! queue holds only the newest frames (the oldest were overwritten).

use std::process::Command;
use std::time::Duration;

use shm_config::bus::{remove_leftover_files, Bus};
use shm_config::ServiceLimits;
use system_tests::*;

#[test]
fn slow_subscriber_never_blocks_the_publisher() {
    let scratch = scratch("slow");
    let rec = scratch.0.join("rec");
    make_recording(&rec, 6);
    let prefix = unique_prefix("slow");
    let limits = ServiceLimits::default();
    let bus = Bus::new(&prefix, &limits, "stalled").unwrap();
    let frames = bus.frames().unwrap();
    let stalled = bus.frame_subscriber(&frames).unwrap();
    let witness = bus.frame_subscriber(&frames).unwrap();
    let mut replay = Command::new(binary("replay"))
        .arg("--dir")
        .arg(&rec)
        .args(["--prefix", prefix.as_str(), "--fps", "200", "--loop"])
        .spawn()
        .unwrap();
    // The witness reads everything; the stalled subscriber reads nothing.
    let target = 10 * limits.frame_subscriber_buffer as u64;
    let mut seen = 0u64;
    let mut last = 0u64;
    for _ in 0..60_000 {
        while let Ok(Some(s)) = witness.receive() {
            seen += 1;
            last = s.user_header().sequence;
        }
        if last >= target || replay.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut got = Vec::new();
    while let Some(s) = stalled.receive().unwrap() {
        got.push(s.user_header().sequence);
    }
    signal(replay.id(), libc::SIGTERM);
    let status = wait_exit(&mut replay, Duration::from_secs(30));
    assert!(
        last >= target,
        "publisher stalled at frame {last} ({seen} seen)"
    );
    assert!(status.success(), "replay: {status}");
    let keep = limits.frame_subscriber_buffer as u64;
    assert!(got.len() as u64 >= keep, "stalled queue: {got:?}");
    assert!(
        got[0] + keep >= target,
        "oldest frames were not overwritten: {got:?}"
    );
    assert!(got.windows(2).all(|w| w[1] == w[0] + 1), "{got:?}");
    drop((stalled, witness, frames, bus));
    remove_leftover_files(&prefix);
}
