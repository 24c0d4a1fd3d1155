//! `bridge run` refuses a bad `[bridge]` table with exit status 2 and one line naming
//! the key; `bridge log --out DIR` writes truth.csv rows that the estimator's
//! `read_truth` reads back as the references the bridge published.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use bridge::vicon::{self, ObjectName, ViconObject};
use common::*;
use shm_config::LeftoverGuard;

fn vicon_table(port: u16, allow: &str, camera_q: &str) -> String {
    format!(
        "[bridge.vicon]\nbind = \"127.0.0.1:{port}\"\nallow = {allow}\nvehicle_body = \"quad\"\n\
         target_in_world = {{ position = [0.0, 0.0, 0.0] }}\n\
         camera_in_body = {{ position = [0.0, 0.0, -0.05], rotation_wxyz = {camera_q} }}\n"
    )
}

#[test]
fn a_bad_bridge_table_exits_2_with_one_line_naming_the_key() {
    let prefix = unique_prefix("cfg");
    let _guard = LeftoverGuard(prefix.clone());
    let scratch = scratch("cfg");
    let port = free_udp_port();
    let good_q = "[0.0, 1.0, 0.0, 0.0]";
    let cases = [
        (
            format!(
                "[bridge]\nenabled = true\nbogus_key = 1\n{}",
                vicon_table(port, "[\"127.0.0.1\"]", good_q)
            ),
            vec!["bogus_key"],
        ),
        (
            format!(
                "[bridge]\nenabled = true\n{}",
                vicon_table(port, "[]", good_q)
            ),
            vec!["bridge.vicon", "allow"],
        ),
        (
            format!(
                "[bridge]\nenabled = true\n{}",
                vicon_table(port, "[\"127.0.0.1\"]", "[0.5, 1.0, 0.0, 0.0]")
            ),
            vec!["bridge.vicon", "camera_in_body", "unit quaternion"],
        ),
    ];
    for (body, names) in cases {
        let cfg = write_config(&scratch.0, &prefix, &body);
        let (status, lines) = BridgeProc::start(&["run"], &cfg).wait_exit(Duration::from_secs(10));
        assert_eq!(status.code(), Some(2), "{body}\n{lines:#?}");
        let said: Vec<_> = lines.iter().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(said.len(), 1, "one line, got {said:#?}");
        for n in names {
            assert!(said[0].contains(n), "`{n}` not in {:?}", said[0]);
        }
    }
}

#[test]
fn bridge_log_writes_truth_rows_the_estimator_reads() {
    let prefix = unique_prefix("log");
    let _guard = LeftoverGuard(prefix.clone());
    let scratch = scratch("log");
    let port = free_udp_port();
    let body = format!(
        "[bridge]\nenabled = true\nreport_period_s = 0\n{}",
        vicon_table(port, "[\"127.0.0.1\"]", "[0.0, 1.0, 0.0, 0.0]")
    );
    let cfg = write_config(&scratch.0, &prefix, &body);
    let watch = RefWatch::new(&prefix);
    let run = BridgeProc::start(&["run"], &cfg);
    let to: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let datagram = |k: u32| {
        let s = f64::from(k);
        let o = ViconObject {
            name: ObjectName::new("quad").unwrap(),
            translation_mm: [100.0 + 3.0 * s, 140.0 - s, 900.0 - 4.0 * s],
            euler_xyz_rad: [0.02 * s, -0.01 * s, 0.3],
        };
        let mut v = Vec::new();
        vicon::encode(k, &[o], 0, &mut v).unwrap();
        v
    };
    let mut refs = Vec::new();
    let up = (0..250).any(|_| {
        let _ = sock.send_to(&datagram(1), to);
        watch.collect_until(&mut refs, Duration::from_millis(20), |v| !v.is_empty())
    });
    assert!(up, "no reference from the bridge: {:#?}", run.lines());

    let out = scratch.0.join("flight");
    let rows_wanted = 10u64;
    let log = BridgeProc::start(
        &[
            "log",
            "--out",
            out.to_str().unwrap(),
            "--count",
            &rows_wanted.to_string(),
            "--for",
            "10",
        ],
        &cfg,
    );
    let until = Instant::now() + Duration::from_secs(5);
    while !shm_config::bus::alive_nodes(&prefix)
        .unwrap_or_default()
        .iter()
        .any(|(n, _)| n == "bridge-log")
    {
        assert!(
            Instant::now() < until,
            "bridge log did not start: {:#?}",
            log.lines()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(50));
    for k in 10..40 {
        sock.send_to(&datagram(k), to).unwrap();
        std::thread::sleep(Duration::from_millis(5));
        refs.extend(watch.drain());
    }
    let (status, log_lines) = log.wait_exit(Duration::from_secs(10));
    assert!(status.success(), "bridge log: {status}, {log_lines:#?}");
    refs.extend(watch.drain());
    let (status, lines) = run.stop();
    drop(watch);
    assert!(status.success(), "bridge: {status}, {lines:#?}");

    let rows = estimator::records::read_truth(&out.join("truth.csv")).expect("read_truth");
    assert_eq!(rows.len() as u64, rows_wanted, "{log_lines:#?}");
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row.frame, i as u64);
        assert_eq!(row.kind, estimator::records::FrameKind::Good);
        let r = refs
            .iter()
            .find(|r| r.t_ns == row.t_ns)
            .unwrap_or_else(|| panic!("row {i} at {} matches no reference", row.t_ns));
        let p = row.pose.position;
        assert!(
            dist([p.x, p.y, p.z], r.position) < 1e-6,
            "row {i}: {p} vs {:?}",
            r.position
        );
        let q = row.pose.wxyz();
        let dot: f64 = q.iter().zip(&r.quaternion_wxyz).map(|(a, b)| a * b).sum();
        assert!(
            dot.abs() > 1.0 - 1e-9,
            "row {i}: {q:?} vs {:?}",
            r.quaternion_wxyz
        );
    }
}
