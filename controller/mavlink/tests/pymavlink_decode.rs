//! pymavlink decodes every message the link sends, in both profiles, and every field
//! we set matches an independent Python computation (tests/py/expect.py).

mod common;

use std::process::Command;

use common::{estimate, from_autopilot, json3, py_dir, python_with_pymavlink};
use mavlink_link::mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavType, ATTITUDE_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA, TIMESYNC_DATA,
};
use mavlink_link::{EstimateMessage, Link, LinkConfig, Profile, Setpoint};

const NOW: u64 = 5_000_000_000;
const P_TC: [f64; 3] = [0.25, 0.10, 0.70];
const ANGLES: [f64; 3] = [0.04, -0.06, 0.3];
const SIGMA: [f64; 6] = [0.004, 0.005, 0.012, 0.010, 0.012, 0.003];
const P_NED: [f64; 3] = [1.0, -2.0, -3.0];
const ATT: [f64; 3] = [0.05, -0.03, 0.8];
const SETPOINT_T: [f64; 3] = [0.1575, 0.0597, 0.4];

fn run(profile: Profile, est_msg: EstimateMessage, offboard: bool) {
    let Some(python) = python_with_pymavlink() else {
        return;
    };
    let cfg = LinkConfig {
        profile,
        position_estimate: est_msg,
        offboard_setpoints: offboard,
        mount_t_bc_frd: [0.01, -0.02, 0.05],
        ..LinkConfig::default()
    };
    let mut link = Link::new(cfg.clone()).unwrap();
    let autopilot = [
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            ..HEARTBEAT_DATA::default()
        }),
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x: P_NED[0] as f32,
            y: P_NED[1] as f32,
            z: P_NED[2] as f32,
            ..LOCAL_POSITION_NED_DATA::default()
        }),
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            roll: ATT[0] as f32,
            pitch: ATT[1] as f32,
            yaw: ATT[2] as f32,
            ..ATTITUDE_DATA::default()
        }),
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 777_000_000_123,
            target_system: 0,
            target_component: 0,
        }),
    ];
    for (seq, msg) in autopilot.iter().enumerate() {
        assert_eq!(link.receive(&from_autopilot(msg, seq as u8), NOW), 1);
    }
    let capture = NOW - 40_000_000;
    link.on_estimate(&estimate(capture, P_TC, ANGLES, SIGMA));
    link.on_setpoint(&Setpoint::new(NOW, SETPOINT_T).unwrap());
    let poll_ns = NOW + 1_000_000;
    let mut out = Vec::new();
    link.poll(poll_ns, &mut out);

    let dir = std::env::temp_dir().join(format!(
        "mavlink-link-decode-{}-{profile:?}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let frames = dir.join("frames.bin");
    std::fs::write(&frames, out.concat()).unwrap();
    // The ATTITUDE / LOCAL_POSITION values went over the wire as f32: give Python those.
    let f32s = |v: [f64; 3]| v.map(|x| f64::from(x as f32));
    let scenario = format!(
        r#"{{"profile": "{}", "frames": "{}", "frame_count": {}, "p_tc": {}, "angles_c": {}, "land": {},
            "t_bc": {}, "p_ned": {}, "att": {}, "size": {}, "sigma": {}, "capture_us": {}, "answer_tc1": {},
            "answer_ts1": 777000000123, "poll_ns": {}, "setpoint_t": {}, "estimate_message": "{}",
            "sys": 1, "comp": 197}}"#,
        if profile == Profile::Px4 {
            "px4"
        } else {
            "ardupilot"
        },
        frames.display(),
        out.len(),
        json3(&P_TC),
        json3(&ANGLES),
        json3(&cfg.landing_point_t),
        json3(&cfg.mount_t_bc_frd),
        json3(&f32s(P_NED)),
        json3(&f32s(ATT)),
        json3(&cfg.target_size_m.unwrap()),
        json3(&SIGMA),
        capture / 1000,
        NOW,
        poll_ns,
        if offboard {
            json3(&SETPOINT_T)
        } else {
            "null".into()
        },
        if est_msg == EstimateMessage::Odometry {
            "odometry"
        } else {
            "vision_position_estimate"
        },
    );
    let path = dir.join("scenario.json");
    std::fs::write(&path, scenario).unwrap();
    let result = Command::new(python)
        .arg(py_dir().join("decode_check.py"))
        .arg(&path)
        .env("MAVLINK20", "1")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&result.stdout).to_string()
        + &String::from_utf8_lossy(&result.stderr);
    println!("{text}");
    assert!(result.status.success(), "pymavlink check failed:\n{text}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn px4_odometry_and_offboard_decode_in_pymavlink() {
    run(Profile::Px4, EstimateMessage::Odometry, true);
}

#[test]
fn px4_vision_position_estimate_decodes_in_pymavlink() {
    run(Profile::Px4, EstimateMessage::VisionPositionEstimate, false);
}

#[test]
fn ardupilot_decodes_in_pymavlink() {
    run(
        Profile::ArduPilot,
        EstimateMessage::VisionPositionEstimate,
        false,
    );
}
