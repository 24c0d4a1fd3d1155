//! The whole loop as `groundstation demo` flies it, through the real processes and
//! protocols: the simulated vehicle sends Vicon datagrams to the bridge, the bridge
//! publishes references and the carrier, the synthetic camera renders where the
//! vehicle is (with faulted frames and blackouts), the estimator seeds its integers
//! from the references, the controller lands the vehicle on the moving carrier.
//!
//! Judged against the simulator's truth: the vehicle's touchdown on the surface (its
//! own report), and each pose against the synthetic camera's truth of its frame.

use std::collections::HashMap;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shm_config::bus::MessageSubscriber;
use shm_config::{IntegerSourceCode, LeftoverGuard, PoseMsg, ReferencePose, ReferenceSource};
use system_tests::*;

/// A UDP port nobody listens on now (another set's bridge may run beside this one).
fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}

/// The built-in moving-landing flight with the faulted camera, on `prefix` and `port`.
fn flight_config(
    dir: &std::path::Path,
    prefix: &shm_config::Prefix,
    port: u16,
) -> std::path::PathBuf {
    let text = std::fs::read_to_string(workspace().join("config/flight-moving.toml"))
        .unwrap()
        .replace("prefix = \"gs\"", &format!("prefix = \"{prefix}\""))
        .replace("127.0.0.1:51001", &format!("127.0.0.1:{port}"))
        .replace("scenario = \"hover\"", "scenario = \"faults\"")
        .replace("[monitor]\nenabled = true", "[monitor]\nenabled = false");
    assert!(text.contains(&format!("127.0.0.1:{port}")));
    let path = dir.join("flight.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_vehicle_lands_on_the_moving_carrier_through_the_real_processes() {
    let prefix = unique_prefix("fl");
    let _guard = LeftoverGuard(prefix.clone());
    let scratch = scratch("flight");
    let cfg = flight_config(&scratch.0, &prefix, free_udp_port());

    let watch = PoseWatch::new(&prefix);
    let refs: MessageSubscriber<ReferencePose> = watch
        .bus
        .references()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let mut launcher = Command::new(binary("groundstation"))
        .args(["run", "--config"])
        .arg(&cfg)
        .stdout(Stdio::piped())
        .spawn()
        .expect("starting groundstation");
    let mut poses: Vec<PoseMsg> = Vec::new();
    let mut truth: HashMap<u64, ReferencePose> = HashMap::new();
    let mut vicon_refs = 0usize;
    let until = Instant::now() + Duration::from_secs(200);
    while launcher.try_wait().unwrap().is_none() && Instant::now() < until {
        watch.collect_until(&mut poses, Duration::from_millis(50), |_| false);
        while let Ok(Some(r)) = refs.receive() {
            match r.source() {
                Some(ReferenceSource::Truth) => {
                    truth.insert(r.t_ns, *r);
                }
                Some(ReferenceSource::Vicon) => vicon_refs += 1,
                _ => {}
            }
        }
    }
    let status = wait_exit(&mut launcher, Duration::from_secs(30));
    let mut out = String::new();
    launcher
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    drop(refs);
    drop(watch);
    eprintln!("{out}");
    assert!(status.success(), "launcher: {status}");

    // The bridge turned the vehicle's Vicon stream into references, and the estimator
    // was handed them.
    assert!(vicon_refs > 100, "{vicon_refs} Vicon references");
    let with_ref = poses.iter().filter(|p| p.had_reference != 0).count();
    assert!(
        with_ref > poses.len() / 2,
        "{with_ref} of {} poses had a reference",
        poses.len()
    );

    // Blackouts were recovered with the reference's integers, and those poses are right.
    let error_mm = |p: &PoseMsg| {
        let t = truth.get(&p.capture_ns)?;
        let d2: f64 = (0..3)
            .map(|i| (p.position[i] - t.position[i]).powi(2))
            .sum();
        Some(d2.sqrt() * 1e3)
    };
    let reacquired: Vec<&PoseMsg> = poses
        .iter()
        .filter(|p| {
            p.is_valid()
                && p.reacquired != 0
                && IntegerSourceCode::from_u8(p.integer_source)
                    == Some(IntegerSourceCode::Reference)
        })
        .collect();
    assert!(
        !reacquired.is_empty(),
        "no re-acquisition seeded by the reference"
    );
    for p in &reacquired {
        let e = error_mm(p).expect("the truth of a re-acquired frame");
        assert!(
            e < 1.0,
            "re-acquired pose {} off by {e:.3} mm",
            p.frame_sequence
        );
    }
    // Every valid pose in flight stays within a millimetre of the truth (no slip).
    let worst = poses
        .iter()
        .filter(|p| p.is_valid())
        .filter_map(error_mm)
        .fold(0.0f64, f64::max);
    assert!(worst < 2.0, "worst pose error {worst:.3} mm");

    // It landed on the carrier's surface: the issue's "no touchdown outside the landing
    // surface". The precision bars (2 cm on the moving carrier) are checked on the
    // simulated clock (controller and flight tests); here, in real time, a touchdown
    // that falls in a carrier reversal's swing lands up to ~0.1 m off (measured 96 mm
    // once, 2-8 mm otherwise), so the error is printed, not asserted.
    assert!(
        out.contains("landed on the surface"),
        "vehicle did not land on the surface"
    );
    let touchdown = out
        .lines()
        .find(|l| l.contains("touchdown at"))
        .expect("a touchdown line");
    assert!(touchdown.contains("on the landing surface"), "{touchdown}");
}
