//! The synthetic camera live over shared memory: `synth live` publishes exactly the
//! frames `SynthSource` renders offline for the same scenario, in order, each with
//! its true pose on the reference service at its capture time; a pose feed drives
//! the camera instead of the scenario, and a frame the feed has no pose for is
//! published flagged corrupt without a reference; a camera following a vehicle that
//! stopped never passes the vehicle's last pose off as a new exposure.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use capture::live::{LiveOptions, LiveSynth};
use capture::shipped::load_scenario;
use capture::synth::SynthSource;
use estimator::Pose;
use nalgebra::Vector3;
use shm_config::messages::FRAME_FLAG_CORRUPT;
use shm_config::{Bus, ReferencePose, ServiceLimits};

mod bus_tap;
use bus_tap::Tap;

/// Collects `n` frames (and every reference) or gives up after `limit`; then waits a
/// moment for the last frame's reference.
fn collect(tap: &Tap, n: usize, limit: Duration) -> (bus_tap::Frames, Vec<ReferencePose>) {
    let (got, mut references) = tap.collect(n, limit);
    std::thread::sleep(Duration::from_millis(20));
    tap.drain_references(&mut references);
    (got, references)
}

fn assert_pose_eq(r: &ReferencePose, want: &Pose, what: &str) {
    let p = want.position;
    let got = r.position.iter().chain(&r.quaternion_wxyz);
    for (a, b) in got.zip([p.x, p.y, p.z].into_iter().chain(want.wxyz())) {
        assert!(
            (a - b).abs() < 1e-12,
            "{what}: reference {r:?}, want {want:?}"
        );
    }
}

#[test]
fn synth_live_publishes_the_offline_frames_in_order_with_their_truth() {
    const N: usize = 4;
    let tap = Tap::new("live");
    let prefix = tap.prefix.clone();
    let child = Command::new(env!("CARGO_BIN_EXE_synth"))
        .args(["live", "hover", "--fps", "40", "--frames", &N.to_string()])
        .args(["--prefix", prefix.as_str()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (got, references) = collect(&tap, N, Duration::from_secs(60));
    let out = child.wait_with_output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "synth live failed: {log}");
    assert_eq!(got.len(), N, "{log}");

    // The same scenario at the same rate, rendered offline.
    let mut scenario = load_scenario(Path::new("hover")).unwrap();
    scenario.rate = 40.0;
    let mut offline = SynthSource::new(scenario.clone()).unwrap();
    let mut want = vec![0u8; offline.frame_bytes()];
    for (k, (h, data)) in got.iter().enumerate() {
        offline.next_frame(&mut want).unwrap();
        assert_eq!((h.sequence, h.source_index), (k as u64, k as u64));
        assert_eq!(h.source_t_ns, scenario.t_ns(k as u64));
        assert_eq!((h.width, h.height, h.stride), (640, 480, 640 * 3));
        assert_eq!(h.flags, 0);
        assert!(
            *data == want,
            "frame {k}: pixels differ from the offline render"
        );
        assert!(h.capture_ns <= h.publish_ns);
        if k > 0 {
            assert!(
                h.capture_ns > got[k - 1].0.capture_ns,
                "frame {k} out of order"
            );
        }
        let r = references
            .iter()
            .find(|r| r.t_ns == h.capture_ns)
            .unwrap_or_else(|| panic!("frame {k}: no reference at its capture time"));
        assert_pose_eq(r, &scenario.pose(k as u64), &format!("frame {k}"));
    }
    assert_eq!(references.len(), N);
}

#[test]
fn a_pose_feed_drives_the_live_camera() {
    let tap = Tap::new("feed");
    let prefix = tap.prefix.clone();
    // A "vehicle" handing poses over a channel: three poses, then nothing.
    let fed: Vec<Pose> = (0..3)
        .map(|i| {
            Pose::from_rpy(
                Vector3::new(0.1, 0.14, 0.5 + 0.05 * i as f64),
                0.02 * i as f64,
                0.0,
                0.1,
            )
        })
        .collect();
    let (tx, rx) = std::sync::mpsc::channel::<Pose>();
    for p in &fed {
        tx.send(*p).unwrap();
    }
    drop(tx);
    let camera_prefix = prefix.clone();
    let camera = std::thread::spawn(move || {
        let bus = Bus::new(&camera_prefix, &ServiceLimits::default(), "synth").unwrap();
        let scenario = load_scenario(Path::new("hover")).unwrap();
        let source = SynthSource::new(scenario)
            .unwrap()
            .with_pose_feed(move |_frame, _t_ns| rx.try_recv().ok());
        let opts = LiveOptions {
            frames: Some(4),
            ..LiveOptions::default()
        };
        LiveSynth::open(source, &opts, &bus).unwrap().run().unwrap()
    });
    let (got, references) = collect(&tap, 4, Duration::from_secs(60));
    let stats = camera.join().unwrap();
    assert_eq!((stats.published, stats.corrupt), (4, 1));
    assert_eq!(got.len(), 4);
    for (k, (h, data)) in got.iter().enumerate().take(3) {
        assert_eq!(h.flags, 0);
        assert_eq!(data.len(), 640 * 480 * 3);
        let r = references.iter().find(|r| r.t_ns == h.capture_ns).unwrap();
        assert_pose_eq(r, &fed[k], &format!("fed frame {k}"));
    }
    let (last, data) = &got[3];
    assert_ne!(
        last.flags & FRAME_FLAG_CORRUPT,
        0,
        "no pose: flagged corrupt"
    );
    assert!(data.is_empty());
    assert!(!references.iter().any(|r| r.t_ns == last.capture_ns));
    assert_eq!(references.len(), 3);
}

#[test]
fn the_live_camera_follows_a_vehicle_in_another_process() {
    let tap = Tap::new("veh");
    let prefix = tap.prefix.clone();
    // The "vehicle": publishes where it is every 5 ms, as a simulation would.
    let at = Pose::from_rpy(Vector3::new(0.09, 0.15, 0.45), 0.03, -0.02, 0.2);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (vehicle_prefix, vehicle_stop) = (prefix.clone(), stop.clone());
    let vehicle = std::thread::spawn(move || {
        let bus = Bus::new(&vehicle_prefix, &ServiceLimits::default(), "vehicle").unwrap();
        let publisher = bus.vehicle().unwrap().publisher_builder().create().unwrap();
        let p = at.position;
        while !vehicle_stop.load(std::sync::atomic::Ordering::Relaxed) {
            let msg = ReferencePose {
                t_ns: shm_config::monotonic_ns(),
                position: [p.x, p.y, p.z],
                quaternion_wxyz: at.wxyz(),
                ..Default::default()
            };
            publisher.send_copy(msg).unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
    });
    let child = Command::new(env!("CARGO_BIN_EXE_synth"))
        .args([
            "live",
            "hover",
            "--fps",
            "40",
            "--frames",
            "3",
            "--follow-vehicle",
        ])
        .args(["--prefix", prefix.as_str()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (got, references) = collect(&tap, 3, Duration::from_secs(60));
    let out = child.wait_with_output().unwrap();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "synth live failed: {log}");
    assert_eq!(got.len(), 3, "{log}");
    for (k, (h, data)) in got.iter().enumerate() {
        assert_eq!(h.flags & FRAME_FLAG_CORRUPT, 0, "frame {k} has no pose");
        assert_eq!(data.len(), 640 * 480 * 3);
        let r = references.iter().find(|r| r.t_ns == h.capture_ns).unwrap();
        assert_pose_eq(r, &at, &format!("frame {k} at the vehicle's pose"));
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    vehicle.join().unwrap();
}

#[test]
fn a_vehicle_that_stops_yields_corrupt_frames_not_old_exposures() {
    const N: usize = 16;
    let tap = Tap::new("stop");
    let prefix = tap.prefix.clone();
    let at = Pose::from_rpy(Vector3::new(0.09, 0.15, 0.45), 0.0, 0.0, 0.1);
    let bus = Bus::new(&prefix, &ServiceLimits::default(), "vehicle").unwrap();
    let publisher = bus.vehicle().unwrap().publisher_builder().create().unwrap();
    let camera_prefix = prefix.clone();
    let camera = std::thread::spawn(move || {
        let bus = Bus::new(&camera_prefix, &ServiceLimits::default(), "synth").unwrap();
        let mut scenario = load_scenario(Path::new("hover")).unwrap();
        scenario.rate = 40.0;
        let opts = LiveOptions {
            frames: Some(N as u64),
            follow_vehicle: true,
            ..LiveOptions::default()
        };
        let source = SynthSource::new(scenario).unwrap();
        LiveSynth::open(source, &opts, &bus).unwrap().run().unwrap()
    });
    // The "vehicle": a pose every 5 ms until the camera sent 4 frames of it, then
    // silent but still there (its last pose stays the newest one).
    let p = at.position;
    let (mut stamps, mut got, mut references) = (Vec::new(), Vec::new(), Vec::new());
    let until = std::time::Instant::now() + Duration::from_secs(60);
    while got.len() < N && std::time::Instant::now() < until {
        let good = got
            .iter()
            .filter(|(h, _): &&(shm_config::FrameHeader, Vec<u8>)| h.flags == 0)
            .count();
        if good < 4 {
            let t_ns = shm_config::monotonic_ns();
            stamps.push(t_ns);
            let msg = ReferencePose {
                t_ns,
                position: [p.x, p.y, p.z],
                quaternion_wxyz: at.wxyz(),
                ..Default::default()
            };
            publisher.send_copy(msg).unwrap();
        }
        while let Ok(Some(s)) = tap.frames.receive() {
            got.push((*s.user_header(), s.payload().to_vec()));
        }
        tap.drain_references(&mut references);
        std::thread::sleep(Duration::from_millis(5));
    }
    let stats = camera.join().unwrap();
    std::thread::sleep(Duration::from_millis(20));
    tap.drain_references(&mut references);
    assert_eq!(got.len(), N);
    // The last frames are sampled many frame periods (25 ms) after the vehicle's
    // last pose: refused, published corrupt without a reference.
    assert!(
        stats.stale >= 1 && stats.stale <= stats.corrupt,
        "{stats:?}"
    );
    let (last, data) = got.last().unwrap();
    assert_ne!(
        last.flags & FRAME_FLAG_CORRUPT,
        0,
        "the last frame: stale pose"
    );
    assert!(data.is_empty());
    assert!(!references.iter().any(|r| r.t_ns == last.capture_ns));
    let good: Vec<_> = got.iter().filter(|(h, _)| h.flags == 0).collect();
    assert!(good.len() >= 4);
    let timed = stats.timing.exposure_to_sent().map_or(0, |s| s.count);
    assert_eq!(timed, good.len() as u64);
    for (h, _) in &good {
        // Exposed when the vehicle was there: one of its stamps, with its truth.
        assert!(stamps.contains(&h.capture_ns), "{h:?}");
        assert!(references.iter().any(|r| r.t_ns == h.capture_ns));
    }
}
