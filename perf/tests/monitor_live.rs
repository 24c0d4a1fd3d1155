//! End to end: a fake process set publishes frames, references and poses with known
//! stage stamps; `perf monitor` attached to it must report exactly those latencies,
//! counts and errors, and its interval log must turn into a report.

use perf::monitor::{run, MonitorOptions};
use perf::stage::Stage;
use shm_config::config::ServiceLimits;
use shm_config::messages::{FrameHeader, PixelFormat, PoseMsg, ReferencePose};
use shm_config::names::Prefix;
use shm_config::{monotonic_ns, Bus};
use std::time::Duration;

const FRAMES: u64 = 30;
/// The frame the estimator "skips" (no pose; the next pose says frames_dropped = 1).
const SKIPPED: u64 = 10;

/// Publishes the fake pipeline once the monitor is subscribed to the poses.
fn fake_pipeline(prefix: Prefix, limits: ServiceLimits) {
    let bus = Bus::new(&prefix, &limits, "fakepipe").unwrap();
    let names = bus.names().clone();
    let frames = bus.frames().unwrap();
    let poses = bus.poses().unwrap();
    let refs = bus.references().unwrap();
    let frame_pub = bus.frame_publisher(&frames).unwrap();
    let pose_pub = poses.publisher_builder().create().unwrap();
    let ref_pub = refs.publisher_builder().create().unwrap();
    let frame_ev = bus
        .notifier(&bus.event(&names.frames_event).unwrap())
        .unwrap();
    let pose_ev = bus
        .notifier(&bus.event(&names.poses_event).unwrap())
        .unwrap();
    let ref_ev = bus
        .notifier(&bus.event(&names.reference_event).unwrap())
        .unwrap();
    use iceoryx2::prelude::PortFactory;
    while poses.dynamic_config().number_of_subscribers() == 0 {
        std::thread::sleep(Duration::from_millis(5));
    }
    for seq in 0..FRAMES {
        let now = monotonic_ns();
        let capture = now - 1_500_000;
        let mut f = frame_pub.loan_slice(4 * 2 * 3).unwrap();
        *f.user_header_mut() = FrameHeader {
            sequence: seq,
            capture_ns: capture,
            publish_ns: capture + 200_000,
            width: 4,
            height: 2,
            stride: 12,
            pixel_format: PixelFormat::Rgb8 as u32,
            ..Default::default()
        };
        f.send().unwrap();
        frame_ev.notify().unwrap();
        ref_pub
            .send_copy(ReferencePose {
                sequence: seq,
                t_ns: capture,
                position: [0.1, 0.2, 0.5],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                ..Default::default()
            })
            .unwrap();
        ref_ev.notify().unwrap();
        if seq != SKIPPED {
            pose_pub
                .send_copy(PoseMsg {
                    frame_sequence: seq,
                    capture_ns: capture,
                    frame_publish_ns: capture + 200_000,
                    receive_ns: capture + 300_000,
                    estimate_start_ns: capture + 400_000,
                    estimate_end_ns: capture + 1_400_000,
                    publish_ns: capture + 1_500_000,
                    // 2 mm off the reference along x.
                    position: [0.102, 0.2, 0.5],
                    quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                    valid: 1,
                    frames_dropped: u32::from(seq == SKIPPED + 1),
                    ..Default::default()
                })
                .unwrap();
            pose_ev.notify().unwrap();
        }
        std::thread::sleep(Duration::from_millis(3));
    }
}

#[test]
fn the_monitor_reports_the_stamps_counts_and_errors_it_was_sent() {
    let prefix = Prefix::new(&format!("tmon{}", std::process::id())).unwrap();
    // First local, so it drops last: removes the set's files from /dev/shm.
    let _cleanup = shm_config::LeftoverGuard(prefix.clone());
    let limits = ServiceLimits::default();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.hlog");
    let opts = MonitorOptions {
        prefix: prefix.clone(),
        limits: limits.clone(),
        budget_ns: 1_000_000,
        period: Duration::from_millis(500),
        log: Some(log.clone()),
        duration: Some(Duration::from_secs(3)),
        reference_tolerance_ns: 0,
        live: false,
    };
    let publisher = std::thread::spawn(move || fake_pipeline(prefix, limits));
    let total = run(&opts).unwrap();
    publisher.join().unwrap();

    let c = total.counts;
    assert_eq!(c.poses, FRAMES - 1);
    assert_eq!(c.valid_poses, FRAMES - 1);
    assert_eq!(c.estimator_dropped, 1);
    assert_eq!(c.poses_lost, 0);
    assert_eq!(c.references, FRAMES);
    assert_eq!(
        c.over_budget,
        FRAMES - 1,
        "1.5 ms capture->pose vs a 1 ms budget"
    );
    // Frames: the monitor's 4-deep frame queue may overflow on a loaded machine; what it
    // did not get it counts as missed.
    assert!(c.frames >= 1 && c.frames + c.frames_missed_here <= FRAMES);

    let stage = |s: Stage| total.stages.iter().find(|(x, _)| *x == s).unwrap().1;
    let near = |v: u64, want: u64| (v as f64 - want as f64).abs() <= want as f64 * 1e-3;
    for (s, want) in [
        (Stage::CaptureToPublish, 200_000),
        (Stage::PublishToReceive, 100_000),
        (Stage::ReceiveToStart, 100_000),
        (Stage::Estimation, 1_000_000),
        (Stage::EndToPosePublish, 100_000),
        (Stage::CaptureToPose, 1_500_000),
    ] {
        let m = stage(s);
        assert_eq!(m.count, FRAMES - 1, "{s:?}");
        assert!(near(m.p50, want) && near(m.max, want), "{s:?}: {m:?}");
    }
    assert_eq!(total.accuracy.scored, FRAMES - 1);
    assert!((total.accuracy.position_max_m - 0.002).abs() < 2e-6);
    // Identical attitudes: 0, recorded at the histogram floor of 1 urad.
    assert!(total.accuracy.angle_max_rad <= 1.01e-6);

    let r = perf::report::run(&log, &dir.path().join("report")).unwrap();
    let row = r
        .summary
        .lines()
        .find(|l| l.starts_with("capture->pose"))
        .unwrap();
    assert!(row.split_whitespace().nth(1) == Some("29"), "{row}");
    assert!(dir.path().join("report/latency_percentiles.png").is_file());
    assert!(dir.path().join("report/accuracy_position.svg").is_file());
}
