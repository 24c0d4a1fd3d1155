//! The process set end to end: launcher + replay + estimator over shared memory.

use std::time::Duration;

use estimator::records::{read_png, read_truth};
use estimator::{Camera, Estimator, EstimatorOptions, Method, RgbImage, Target};
use shm_config::bus::leftover_files;
use system_tests::*;

const FRAMES: usize = 12;

/// Every frame gives exactly one pose, in order, with every stage stamped, equal
/// to the estimator library run offline on the same frames; valid poses are near
/// the truth; nothing is dropped; nothing is left in shared memory.
#[test]
fn every_pose_arrives_in_order_and_equals_the_offline_path() {
    let scratch = scratch("offline");
    let rec = scratch.0.join("rec");
    make_recording(&rec, FRAMES);
    let prefix = unique_prefix("off");
    let cfg = write_config(&scratch.0, &prefix, &rec, "as_fast_as_possible = true");
    let watch = PoseWatch::new(&prefix);
    let mut launcher = launch(&cfg);
    let mut poses = Vec::new();
    let complete = watch.collect_until(&mut poses, Duration::from_secs(120), |p| p.len() >= FRAMES);
    let status = wait_exit(&mut launcher, Duration::from_secs(60));
    drop(watch);
    assert!(complete, "only {} of {FRAMES} poses arrived", poses.len());
    assert!(status.success(), "launcher: {status}");
    assert_eq!(poses.len(), FRAMES);

    let truth = read_truth(&rec.join("truth.csv")).unwrap();
    let mut offline = Estimator::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        Method::Moire,
        EstimatorOptions::default(),
    );
    for (i, p) in poses.iter().enumerate() {
        assert_eq!(p.frame_sequence, i as u64, "out of order");
        assert_eq!(p.source_index, truth[i].frame);
        assert_eq!(p.frames_dropped, 0);
        let stamps = [
            p.capture_ns,
            p.frame_publish_ns,
            p.receive_ns,
            p.estimate_start_ns,
            p.estimate_end_ns,
            p.publish_ns,
        ];
        assert!(
            stamps[0] > 0 && stamps.windows(2).all(|w| w[0] <= w[1]),
            "stamps {stamps:?}"
        );

        let frame = read_png(&rec.join(format!("frames/{:06}.png", truth[i].frame))).unwrap();
        let image = RgbImage::new(frame.width, frame.height, frame.width * 3, &frame.data).unwrap();
        let want = offline.estimate(&image, p.capture_ns, None);
        match want {
            Ok(fix) => {
                assert!(
                    p.is_valid(),
                    "frame {i}: offline has a pose, real time has {}",
                    p.reason
                );
                let q = fix.pose.wxyz();
                let pos = fix.pose.position;
                let got = p.position.iter().chain(&p.quaternion_wxyz);
                let want = [pos.x, pos.y, pos.z].into_iter().chain(q);
                for (g, w) in got.zip(want) {
                    assert!(
                        (g - w).abs() < 1e-9,
                        "frame {i}: real time {:?} {:?}, offline {pos:?} {q:?}",
                        p.position,
                        p.quaternion_wxyz
                    );
                }
                let t = truth[i].pose.position;
                let err = ((p.position[0] - t.x).powi(2)
                    + (p.position[1] - t.y).powi(2)
                    + (p.position[2] - t.z).powi(2))
                .sqrt();
                assert!(err < 0.05, "frame {i}: {err} m from the truth");
            }
            Err(reason) => {
                assert!(!p.is_valid(), "frame {i}: offline says {reason:?}");
                assert_eq!(p.reason, reason as u16);
            }
        }
    }
    assert!(poses.iter().any(|p| p.is_valid()), "no valid pose at all");
    // The test's node outlived the set, so iceoryx2's persistent per-domain node
    // counter may remain (the last one out removes it); nothing else may.
    let left = leftover_files(&prefix);
    assert!(
        left.iter()
            .all(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "left behind: {left:?}"
    );
    shm_config::bus::remove_leftover_files(&prefix);
}

/// SIGKILL of the estimator mid-run: the launcher cleans its stale resources and
/// restarts it, poses flow again, and after SIGTERM nothing is left behind.
#[test]
fn killed_estimator_is_restarted_and_shutdown_is_clean() {
    let scratch = scratch("kill");
    let rec = scratch.0.join("rec");
    make_recording(&rec, 8);
    let prefix = unique_prefix("kill");
    let cfg = write_config(&scratch.0, &prefix, &rec, "loop = true\nfps = 40.0");
    let watch = PoseWatch::new(&prefix);
    let mut launcher = launch(&cfg);
    let mut poses = Vec::new();
    assert!(
        watch.collect_until(&mut poses, Duration::from_secs(60), |p| p.len() >= 5),
        "no poses before the kill"
    );
    let pid = node_pid(&prefix, "estimator").expect("estimator node");
    signal(pid, libc::SIGKILL);
    let before = poses.last().unwrap().frame_sequence;
    // Poses of frames after the kill, from a new estimator process.
    let recovered = watch.collect_until(&mut poses, Duration::from_secs(60), |p| {
        p.iter().filter(|m| m.frame_sequence > before + 5).count() >= 5
    });
    let new_pid = node_pid(&prefix, "estimator");
    // Leave before the launcher shuts down, so it is the last one out.
    drop(watch);
    signal(launcher.id(), libc::SIGTERM);
    let status = wait_exit(&mut launcher, Duration::from_secs(30));
    assert!(recovered, "poses did not flow again after the kill");
    assert!(new_pid.is_some_and(|p| p != pid), "estimator not restarted");
    assert!(status.success(), "launcher: {status}");
    let left = leftover_files(&prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// A bad config stops the launcher with an error naming the key, before any
/// process starts.
#[test]
fn bad_config_is_refused_naming_the_key() {
    let scratch = scratch("badcfg");
    let path = scratch.0.join("bad.toml");
    std::fs::write(
        &path,
        "[source]\nkind = \"replay\"\ndir = \"x\"\nfsp = 20\n",
    )
    .unwrap();
    let out = std::process::Command::new(binary("groundstation"))
        .args(["run", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fsp"), "{err}");
}
