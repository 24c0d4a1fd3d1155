//! Helpers shared by the pymavlink tests: finding python, building inputs, encoding
//! what an autopilot would send.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

use mavlink_link::mavlink::dialects::common::MavMessage;
use mavlink_link::mavlink::{MAVLinkV2MessageRaw, MavHeader};
use mavlink_link::Estimate;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// `python3` when it can import pymavlink, else `None` (with the reason printed).
pub fn python_with_pymavlink() -> Option<String> {
    let ok = Command::new("python3")
        .args(["-c", "import pymavlink.dialects.v20.common"])
        .output()
        .map(|o| o.status.success());
    match ok {
        Ok(true) => Some("python3".into()),
        Ok(false) => {
            eprintln!("SKIPPED: python3 has no pymavlink (pip install pymavlink)");
            None
        }
        Err(e) => {
            eprintln!("SKIPPED: no python3 ({e})");
            None
        }
    }
}

/// The directory of the Python checkers.
pub fn py_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/py")
}

/// An estimate from CONVENTIONS.md angles: R_TC = R_TL Rz(yaw) Ry(roll) Rx(pitch).
pub fn estimate(capture_ns: u64, p: [f64; 3], angles: [f64; 3], sigma: [f64; 6]) -> Estimate {
    let [roll, pitch, yaw] = angles;
    let r_tl = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let r = r_tl
        * Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), yaw).into_inner()
        * Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), roll).into_inner()
        * Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), pitch).into_inner();
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let q = q.quaternion();
    Estimate::new(capture_ns, p, [q.w, q.i, q.j, q.k], sigma).unwrap()
}

/// A frame as the autopilot (system 1, component 1) would send it.
pub fn from_autopilot(msg: &MavMessage, seq: u8) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        },
        msg,
    );
    raw.raw_bytes().to_vec()
}

/// `[a, b, c]` as JSON.
pub fn json3(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", parts.join(", "))
}
