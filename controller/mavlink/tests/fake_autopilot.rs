//! A fake autopilot in Python (pymavlink, loopback UDP) talks to the link driven over a
//! std UdpSocket, in both profiles; Python checks our answers, we check what we learnt.

mod common;

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{estimate, json3, py_dir, python_with_pymavlink};
use mavlink_link::mavlink::dialects::common::MavAutopilot;
use mavlink_link::{Link, LinkConfig, Profile};

const OFFSET_NS: i64 = 7_000_000_000;
const P_TC: [f64; 3] = [0.05, 0.20, 0.60];
const ANGLES: [f64; 3] = [-0.05, 0.03, -0.4];

/// CLOCK_MONOTONIC, the clock Python's time.monotonic_ns() reads too.
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn run(profile: Profile) {
    let Some(python) = python_with_pymavlink() else {
        return;
    };
    let cfg = LinkConfig {
        profile,
        rate_hz: 25.0,
        // Loopback is fast, but a loaded CI machine may delay Python: accept slow replies
        // and bound the offset error by half this round trip below.
        timesync_max_rtt_ms: 500,
        ..LinkConfig::default()
    };
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(2)))
        .unwrap();
    let port = sock.local_addr().unwrap().port();
    let scenario = format!(
        r#"{{"p_tc": {}, "angles_c": {}, "land": {}, "t_bc": {}, "size": {}}}"#,
        json3(&P_TC),
        json3(&ANGLES),
        json3(&cfg.landing_point_t),
        json3(&cfg.mount_t_bc_frd),
        json3(&cfg.target_size_m.unwrap()),
    );
    let name = if profile == Profile::Px4 {
        "px4"
    } else {
        "ardupilot"
    };
    let mut child = Command::new(python)
        .arg(py_dir().join("fake_autopilot.py"))
        .args([port.to_string(), name.to_string(), scenario])
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    let mut link = Link::new(cfg).unwrap();
    let mut peer = None;
    let mut buf = [0u8; 2048];
    let mut out = Vec::new();
    let mut last_estimate = 0;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if let Ok((n, from)) = sock.recv_from(&mut buf) {
            link.receive(&buf[..n], monotonic_ns());
            peer = Some(from);
        }
        let now = monotonic_ns();
        if now - last_estimate >= 20_000_000 {
            // The pose stays put; its capture time is 30 ms before it reaches us.
            link.on_estimate(&estimate(now - 30_000_000, P_TC, ANGLES, [0.01; 6]));
            last_estimate = now;
        }
        link.poll(now, &mut out);
        for datagram in out.drain(..) {
            if let Some(peer) = peer {
                sock.send_to(&datagram, peer).unwrap();
            }
        }
    };
    let output = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&output.stdout).to_string()
        + &String::from_utf8_lossy(&output.stderr);
    println!("{text}");
    assert!(status.success(), "fake autopilot ({name}) failed:\n{text}");

    let st = link.status(monotonic_ns());
    let hb = st.autopilot.expect("autopilot heartbeat tracked");
    let want = if profile == Profile::Px4 {
        MavAutopilot::MAV_AUTOPILOT_PX4
    } else {
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
    };
    assert_eq!(hb.autopilot, want);
    assert!(hb.armed);
    assert_eq!(hb.custom_mode, 4);
    assert_eq!((hb.system_id, hb.component_id), (1, 1));
    // Every reply used had a round trip under 500 ms, so each sample, and their mean,
    // is within 250 ms of the true offset.
    let offset = st
        .offset_ns
        .expect("offset from the fake autopilot's TIMESYNC answers");
    assert!((offset - OFFSET_NS).abs() <= 250_000_000, "offset {offset}");
    assert_eq!(
        st.parse.bad_crc + st.parse.unknown_id + st.parse.truncated,
        0,
        "{:?}",
        st.parse
    );
    assert!(
        st.sent.landing_targets >= 3 && st.timesync.answered >= 1,
        "{:?}",
        st
    );
}

#[test]
fn px4_fake_autopilot_over_udp() {
    run(Profile::Px4);
}

#[test]
fn ardupilot_fake_autopilot_over_udp() {
    run(Profile::ArduPilot);
}
