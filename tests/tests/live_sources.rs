//! The process set on frame sources other than a PNG directory: the synthetic camera
//! live (`synth live`), an MCAP recording (`replay --mcap`), and a camera that is
//! not there. Poses are checked against the truth the sources publish on the
//! reference service, paired by capture time as the launcher's summary pairs them.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use shm_config::bus::{leftover_files, MessageSubscriber};
use shm_config::{LeftoverGuard, PoseMsg, Prefix, ReferencePose};
use system_tests::*;

/// A config for `prefix` with the given `[source]` body, monitor off.
fn config(dir: &Path, prefix: &Prefix, source: &str) -> std::path::PathBuf {
    let text = format!(
        "prefix = \"{prefix}\"\n[source]\n{source}\n[monitor]\nenabled = false\n\
         [supervisor]\nrestart_backoff_ms = 100\nshutdown_grace_ms = 5000\n"
    );
    let path = dir.join("groundstation.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs the set of `cfg` until `n` poses came (or the launcher ended), with the
/// references seen meanwhile (by time).
fn run_set(prefix: &Prefix, cfg: &Path, n: usize) -> (Vec<PoseMsg>, HashMap<u64, ReferencePose>) {
    let watch = PoseWatch::new(prefix);
    let refs: MessageSubscriber<ReferencePose> = watch
        .bus
        .references()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let mut launcher = launch(cfg);
    let mut poses = Vec::new();
    let mut references = HashMap::new();
    let until = Instant::now() + Duration::from_secs(120);
    let mut ended = false;
    while poses.len() < n && !ended && Instant::now() < until {
        // Whether it ended before this last collection: its poses are all out then.
        ended = launcher.try_wait().unwrap().is_some();
        watch.collect_until(&mut poses, Duration::from_millis(50), |p| p.len() >= n);
        while let Ok(Some(r)) = refs.receive() {
            references.insert(r.t_ns, *r);
        }
    }
    let status = wait_exit(&mut launcher, Duration::from_secs(60));
    while let Ok(Some(r)) = refs.receive() {
        references.insert(r.t_ns, *r);
    }
    drop(refs);
    drop(watch);
    assert!(status.success(), "launcher: {status}");
    (poses, references)
}

/// Every pose in order, one per frame; valid poses within `max_err_m` of the truth
/// published at their capture time; at least `min_valid` of them.
fn check_poses(
    poses: &[PoseMsg],
    refs: &HashMap<u64, ReferencePose>,
    n: usize,
    min_valid: usize,
    max_err_m: f64,
) {
    assert_eq!(poses.len(), n, "poses: {poses:?}");
    let mut valid = 0;
    for (k, p) in poses.iter().enumerate() {
        assert_eq!(p.frame_sequence, k as u64, "out of order");
        assert_eq!(p.source_index, k as u64);
        assert_eq!(p.frames_dropped, 0, "frame {k}");
        let r = refs.get(&p.capture_ns).unwrap_or_else(|| {
            let mut times: Vec<_> = refs.keys().collect();
            times.sort();
            let caps: Vec<_> = poses.iter().map(|p| p.capture_ns).collect();
            panic!("frame {k}: no truth at its capture time; truth at {times:?}, poses at {caps:?}")
        });
        if !p.is_valid() {
            continue;
        }
        valid += 1;
        let err = (0..3)
            .map(|i| (p.position[i] - r.position[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let dot: f64 = (0..4)
            .map(|i| p.quaternion_wxyz[i] * r.quaternion_wxyz[i])
            .sum();
        let angle = 2.0 * dot.abs().min(1.0).acos();
        assert!(
            err < max_err_m,
            "frame {k}: {:.3} mm from the truth",
            err * 1e3
        );
        assert!(angle < 0.2f64.to_radians(), "frame {k}: {angle} rad off");
    }
    assert!(valid >= min_valid, "only {valid} of {n} poses valid");
}

fn assert_no_leftovers(prefix: &Prefix) {
    // The test's node outlived the set, so iceoryx2's per-domain node counter may
    // remain (the last one out removes it); nothing else may.
    let left = leftover_files(prefix);
    assert!(
        left.iter()
            .all(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "left behind: {left:?}"
    );
    shm_config::bus::remove_leftover_files(prefix);
}

/// The synthetic camera live: 12 frames of the built-in descent (the 0.9 m hover at
/// its start, the hardest height), each pose sub-millimetre from its truth. At
/// 10 Hz, so that only a stall of the estimator over 100 ms (a loaded CI machine)
/// could make it skip a frame for a newer one.
#[test]
fn synth_source_poses_arrive_in_order_and_sub_millimetre_from_the_truth() {
    const N: usize = 12;
    let scratch = scratch("synth");
    let prefix = unique_prefix("syn");
    // Removes the set's files even when an assertion fails (drops last).
    let _guard = LeftoverGuard(prefix.clone());
    let cfg = config(
        &scratch.0,
        &prefix,
        &format!("kind = \"synth\"\nscenario = \"descent\"\nframes = {N}\nfps = 10.0\n"),
    );
    let (poses, refs) = run_set(&prefix, &cfg, N);
    assert_eq!(refs.len(), N, "one truth per frame");
    check_poses(&poses, &refs, N, N - 2, 1e-3);
    assert_no_leftovers(&prefix);
}

/// An MCAP recording made by `synth record --mcap`, replayed by the launcher as
/// fast as the estimator takes it, truth from its /reference channel.
#[test]
fn mcap_source_poses_arrive_in_order_near_the_recorded_truth() {
    const N: usize = 8;
    let scratch = scratch("mcap");
    let file = scratch.0.join("hover.mcap");
    let status = Command::new(binary("synth"))
        .args(["record", "hover", "--frames", &N.to_string(), "--mcap"])
        .arg(&file)
        .status()
        .unwrap();
    assert!(status.success(), "synth record failed");
    let prefix = unique_prefix("mcap");
    // Removes the set's files even when an assertion fails (drops last).
    let _guard = LeftoverGuard(prefix.clone());
    let source = format!(
        "kind = \"mcap\"\nfile = \"{}\"\nas_fast_as_possible = true\n",
        file.display()
    );
    let cfg = config(&scratch.0, &prefix, &source);
    let (poses, refs) = run_set(&prefix, &cfg, N);
    check_poses(&poses, &refs, N, N - 2, 1e-3);
    assert_no_leftovers(&prefix);
}

/// A camera that is not plugged in: the launcher says so, naming the key, and
/// starts nothing.
#[test]
fn missing_camera_is_a_clear_error() {
    let scratch = scratch("v4l");
    let prefix = unique_prefix("v4l");
    // Removes the set's files even when an assertion fails (drops last).
    let _guard = LeftoverGuard(prefix.clone());
    let cfg = config(
        &scratch.0,
        &prefix,
        "kind = \"v4l\"\ndevice = \"/dev/video-not-here\"\nwidth = 640\nheight = 480\npixel_format = \"mjpg\"\n",
    );
    let out = Command::new(binary("groundstation"))
        .args(["run", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("source.device") && err.contains("/dev/video-not-here"),
        "{err}"
    );
    shm_config::bus::remove_leftover_files(&prefix);
}
