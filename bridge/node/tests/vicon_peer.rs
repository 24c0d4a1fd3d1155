//! The `bridge` process on a Vicon stream over loopback UDP: datagrams from the
//! library's encoder and from a sender written independently in Python
//! (`struct.pack` from the layout) give references equal to the truth composed here
//! by hand (4 x 4 matrices, T_TC = T_WT^-1 T_WB T_BC); a peer off the allow-list,
//! malformed datagrams and silence are counted or reported and the stream goes on.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::process::Command;
use std::time::Duration;

use bridge::vicon::{self, ObjectName, ViconObject};
use common::*;
use shm_config::{LeftoverGuard, ReferencePose, ReferenceSource, REF_POSITION_ONLY};

const PERIOD_S: f64 = 0.01;

/// The rig of the config: camera in body, T in the Vicon world.
struct Rig {
    camera_in_body: ([f64; 3], [f64; 4]),
    target_in_world: ([f64; 3], [f64; 4]),
}

fn unit(q: [f64; 4]) -> [f64; 4] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

fn rig() -> Rig {
    let h = 15f64.to_radians();
    Rig {
        camera_in_body: ([0.02, -0.01, -0.05], unit([0.05, 0.99, 0.08, -0.03])),
        target_in_world: ([1.5, -0.7, 0.1], [h.cos(), 0.0, 0.0, h.sin()]),
    }
}

fn placement((p, q): ([f64; 3], [f64; 4])) -> String {
    format!("{{ position = {p:?}, rotation_wxyz = {q:?} }}")
}

fn config(port: u16, stale_ms: u64) -> String {
    let r = rig();
    format!(
        "[bridge]\nenabled = true\nstale_timeout_ms = {stale_ms}\nreport_period_s = 0\n\
         [bridge.vicon]\nbind = \"127.0.0.1:{port}\"\nallow = [\"127.0.0.1\"]\n\
         vehicle_body = \"quad\"\nframe_period_s = {PERIOD_S}\n\
         target_in_world = {}\ncamera_in_body = {}\n",
        placement(r.target_in_world),
        placement(r.camera_in_body)
    )
}

/// The vehicle's object of frame `k`: mm and Vicon's Euler XYZ angles.
fn body(k: u32) -> ([f64; 3], [f64; 3]) {
    let s = f64::from(k);
    (
        [1200.0 + 7.0 * s, -650.0 + 3.5 * s, 900.0 - 2.0 * s],
        [0.05 + 0.01 * s, -0.1 + 0.004 * s, 0.3 - 0.02 * s],
    )
}

/// T_TC of frame `k`, composed by hand.
fn truth(k: u32) -> Hom {
    let r = rig();
    let (t_mm, [a, b, c]) = body(k);
    let wb = Hom::new(euler_xyz(a, b, c), t_mm.map(|v| v / 1000.0));
    let bc = Hom::new(quat_matrix(r.camera_in_body.1), r.camera_in_body.0);
    let wt = Hom::new(quat_matrix(r.target_in_world.1), r.target_in_world.0);
    wt.inverse().mul(&wb).mul(&bc)
}

fn datagram(k: u32, name: &str) -> Vec<u8> {
    let (t, e) = body(k);
    let o = ViconObject {
        name: ObjectName::new(name).unwrap(),
        translation_mm: t,
        euler_xyz_rad: e,
    };
    let mut out = Vec::new();
    vicon::encode(k, &[o], 0, &mut out).unwrap();
    out
}

/// The Vicon frame number of a reference (its sensor time over the period).
fn frame_of(r: &ReferencePose) -> u32 {
    (r.sensor_t_ns as f64 / (PERIOD_S * 1e9)).round() as u32
}

fn check(r: &ReferencePose) {
    let k = frame_of(r);
    let t = truth(k);
    assert_eq!(r.source, ReferenceSource::Vicon as u32);
    assert_eq!(r.flags & REF_POSITION_ONLY, 0, "a full pose");
    assert!(
        r.quaternion_wxyz[0] >= 0.0,
        "qw >= 0: {:?}",
        r.quaternion_wxyz
    );
    let dp = dist(r.position, t.translation());
    assert!(
        dp < 1e-9,
        "frame {k}: position {:?} vs {:?}",
        r.position,
        t.translation()
    );
    let dr = t.rotation_diff(&quat_matrix(r.quaternion_wxyz));
    assert!(dr < 1e-9, "frame {k}: rotation off by {dr}");
    assert!(r.receive_ns > 0 && r.publish_ns >= r.receive_ns);
}

/// Sends `dg` and waits for the reference of frame `k`.
fn send_and_expect(sock: &UdpSocket, to: SocketAddr, dg: &[u8], k: u32, w: &RefWatch) {
    sock.send_to(dg, to).unwrap();
    let mut got = Vec::new();
    let ok = w.collect_until(&mut got, Duration::from_secs(2), |v| {
        v.iter().any(|r| frame_of(r) == k)
    });
    assert!(ok, "no reference for frame {k}; got {got:?}");
    got.iter().for_each(check);
}

/// A Vicon sender from the documented layout alone: `<I B` header, then per object
/// `<B H` item header and `24s 6d` (mm, rad).
const PY_SENDER: &str = r#"
import socket, struct, sys, time
port, frames = int(sys.argv[1]), [int(v) for v in sys.argv[2].split(",")]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
for k in frames:
    t = (1200.0 + 7.0 * k, -650.0 + 3.5 * k, 900.0 - 2.0 * k)
    e = (0.05 + 0.01 * k, -0.1 + 0.004 * k, 0.3 - 0.02 * k)
    item = struct.pack("<BH24s6d", 0, 72, b"quad", *t, *e)
    s.sendto(struct.pack("<IB", k, 1) + item, ("127.0.0.1", port))
    time.sleep(0.003)
"#;

#[test]
fn vicon_datagrams_become_references_and_faults_are_counted() {
    let prefix = unique_prefix("vic");
    let _guard = LeftoverGuard(prefix.clone());
    let scratch = scratch("vicon");
    let port = free_udp_port();
    let cfg = write_config(&scratch.0, &prefix, &config(port, 300));
    let watch = RefWatch::new(&prefix);
    let bridge = BridgeProc::start(&["run"], &cfg);
    let to: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();

    // Until the bridge listens and publishes: frame 1, every 20 ms.
    let mut got = Vec::new();
    let up = (0..250).any(|_| {
        let _ = sock.send_to(&datagram(1, "quad"), to);
        watch.collect_until(&mut got, Duration::from_millis(20), |v| !v.is_empty())
    });
    assert!(up, "no reference from the bridge: {:#?}", bridge.lines());
    got.iter().for_each(check);

    // The library's encoder.
    for k in 10..30 {
        send_and_expect(&sock, to, &datagram(k, "quad"), k, &watch);
    }

    // The independent Python sender.
    let py: Vec<u32> = (100..120).collect();
    let list = py.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
    let status = Command::new("python3")
        .args(["-c", PY_SENDER, &port.to_string(), &list])
        .status()
        .expect("python3");
    assert!(status.success());
    let mut got = Vec::new();
    let all = watch.collect_until(&mut got, Duration::from_secs(3), |v| {
        py.iter().all(|k| v.iter().any(|r| frame_of(r) == *k))
    });
    assert!(
        all,
        "python frames missing: {:?}",
        got.iter().map(frame_of).collect::<Vec<_>>()
    );
    got.iter().for_each(check);

    // Off the allow-list: 127.0.0.2 is loopback too, but not allowed.
    let stranger = UdpSocket::bind("127.0.0.2:0").unwrap();
    stranger.send_to(&datagram(40, "quad"), to).unwrap();
    // Malformed: truncated, NaN, wrong item size, an unknown body.
    sock.send_to(&datagram(41, "quad")[..40], to).unwrap();
    let mut nan = Vec::new();
    let o = ViconObject {
        name: ObjectName::new("quad").unwrap(),
        translation_mm: [f64::NAN, 0.0, 1.0],
        euler_xyz_rad: [0.0; 3],
    };
    vicon::encode(42, &[o], 0, &mut nan).unwrap();
    sock.send_to(&nan, to).unwrap();
    let mut wrong = vec![43, 0, 0, 0, 1, 0, 71, 0];
    wrong.extend([0u8; 71]);
    sock.send_to(&wrong, to).unwrap();
    sock.send_to(&datagram(44, "ghost"), to).unwrap();
    // The stream goes on (loopback keeps the order: 45 comes after the faults).
    sock.send_to(&datagram(45, "quad"), to).unwrap();
    let mut got = Vec::new();
    let on = watch.collect_until(&mut got, Duration::from_secs(2), |v| {
        v.iter().any(|r| frame_of(r) == 45)
    });
    assert!(
        on,
        "the stream stopped after the faults: {:#?}",
        bridge.lines()
    );
    assert!(
        got.iter().all(|r| !(40..45).contains(&frame_of(r))),
        "a refused datagram gave a reference: {got:?}"
    );
    got.iter().for_each(check);

    // Silence: reported stale, then resumed by the next datagram.
    let count = |what: &str| bridge.lines().iter().filter(|l| l.contains(what)).count();
    let stale_before = count("vicon is stale");
    let resumed_before = count("vicon resumed");
    let became_stale = (0..300).any(|_| {
        std::thread::sleep(Duration::from_millis(10));
        count("vicon is stale") > stale_before
    });
    assert!(became_stale, "silence not reported: {:#?}", bridge.lines());
    send_and_expect(&sock, to, &datagram(50, "quad"), 50, &watch);
    assert!(
        (0..200).any(|_| {
            std::thread::sleep(Duration::from_millis(10));
            count("vicon resumed") > resumed_before
        }),
        "resumption not reported: {:#?}",
        bridge.lines()
    );

    let (status, lines) = bridge.stop();
    drop(watch);
    assert!(status.success(), "bridge: {status}, {lines:#?}");
    for (reason, n) in [
        ("not_allowed", 1),
        ("truncated", 1),
        ("non_finite", 1),
        ("wrong_item_size", 1),
        ("unknown_body", 1),
    ] {
        assert_eq!(dropped(&lines, reason), n, "{reason}: {lines:#?}");
    }
    assert!(dropped(&lines, "stale") >= 1, "{lines:#?}");
}
