//! The `bridge` process on an OptiTrack NatNet 4.1 stream over loopback UDP, sent by
//! the `natnet` crate's synthetic server: a model definition names the bodies, then
//! frames of a vehicle over a tracked carrier give the camera in T (composed by hand:
//! T_TC = (T_WK T_KT)^-1 T_WB T_BC) on the reference service and T in the world on the
//! carrier service.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use common::*;
use natnet::{DataSet, ModelDef, PlannedBody, RigidBodyDef, SyntheticServer, Version};
use shm_config::{LeftoverGuard, ReferencePose, ReferenceSource};

const DRONE: i32 = 3;
const CARRIER: i32 = 9;

fn model() -> ModelDef {
    let body = |id, name: &str| {
        DataSet::RigidBody(RigidBodyDef {
            name: name.into(),
            id,
            parent_id: -1,
            offset: [0.0; 3],
            tail: 0i32.to_le_bytes().to_vec(), // no markers
        })
    };
    ModelDef {
        datasets: vec![body(DRONE, "drone"), body(CARRIER, "carrier")],
    }
}

/// Unit quaternion (x, y, z, w) of `angle` about the unit `axis`, as f32 for the wire.
fn xyzw(axis: [f64; 3], angle: f64) -> [f32; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [axis[0] * s, axis[1] * s, axis[2] * s, c].map(|v| v as f32)
}

/// The wire f32 quaternion (x, y, z, w) as a rotation matrix (normalised in f64).
fn wire_matrix(q: [f32; 4]) -> [[f64; 3]; 3] {
    let [x, y, z, w] = q.map(f64::from);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    quat_matrix([w / n, x / n, y / n, z / n])
}

/// Drone and carrier of frame `k` (positions f32 as on the wire).
fn bodies(k: i32) -> [PlannedBody; 2] {
    let s = k as f64;
    let carrier = PlannedBody::tracked(
        CARRIER,
        [0.4 + 0.003 * k as f32, -1.2, 0.05],
        xyzw([0.0, 0.0, 1.0], 0.2 + 0.01 * s),
    );
    let drone = PlannedBody::tracked(
        DRONE,
        [0.55 + 0.002 * k as f32, -1.1, 0.9 - 0.004 * k as f32],
        xyzw([0.6, 0.0, 0.8], 0.15 - 0.005 * s),
    );
    [drone, carrier]
}

const TARGET_IN_CARRIER: ([f64; 3], [f64; 4]) = ([0.1, 0.05, 0.02], [1.0, 0.0, 0.0, 0.0]);
const CAMERA_IN_BODY: ([f64; 3], [f64; 4]) = ([0.0, 0.0, -0.05], [0.0, 1.0, 0.0, 0.0]);

fn hom(b: &PlannedBody) -> Hom {
    Hom::new(wire_matrix(b.orientation), b.position.map(f64::from))
}

/// (T_TC, T_WT) of frame `k`.
fn truth(k: i32) -> (Hom, Hom) {
    let [drone, carrier] = bodies(k);
    let kt = Hom::new(quat_matrix(TARGET_IN_CARRIER.1), TARGET_IN_CARRIER.0);
    let bc = Hom::new(quat_matrix(CAMERA_IN_BODY.1), CAMERA_IN_BODY.0);
    let wt = hom(&carrier).mul(&kt);
    (wt.inverse().mul(&hom(&drone)).mul(&bc), wt)
}

fn config(port: u16) -> String {
    let p = |(t, q): ([f64; 3], [f64; 4])| format!("{{ position = {t:?}, rotation_wxyz = {q:?} }}");
    format!(
        "[bridge]\nenabled = true\nreport_period_s = 0\n\
         [bridge.optitrack]\nbind = \"127.0.0.1:{port}\"\nallow = [\"127.0.0.1\"]\n\
         vehicle_body = \"drone\"\ncarrier_body = \"carrier\"\nnatnet_version = [4, 1]\n\
         up_axis = \"z\"\ntarget_in_carrier = {}\ncamera_in_body = {}\n",
        p(TARGET_IN_CARRIER),
        p(CAMERA_IN_BODY)
    )
}

/// Frame number from the sensor time (the server's timestamp is k * 10 ms).
fn frame_of(r: &ReferencePose) -> i32 {
    (r.sensor_t_ns as f64 / 1e7).round() as i32
}

#[test]
fn natnet_frames_become_camera_and_carrier_poses() {
    let prefix = unique_prefix("nat");
    let _guard = LeftoverGuard(prefix.clone());
    let scratch = scratch("natnet");
    let port = free_udp_port();
    let cfg = write_config(&scratch.0, &prefix, &config(port));
    let refs = RefWatch::new(&prefix);
    let carrier = RefWatch::carrier(&prefix);
    let bridge = BridgeProc::start(&["run"], &cfg);
    let to: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let server = SyntheticServer::new(Version::V4_1, 1_000_000);
    let md = server.model_def_datagram(&model()).unwrap();
    let frame = |k: i32| server.datagram(k, f64::from(k) * 0.01, &bodies(k)).unwrap();

    // Until the bridge listens: the model definitions, then frame 1, every 20 ms.
    let mut got = Vec::new();
    let up = (0..250).any(|_| {
        let _ = sock.send_to(&md, to);
        let _ = sock.send_to(&frame(1), to);
        refs.collect_until(&mut got, Duration::from_millis(20), |v| !v.is_empty())
    });
    assert!(up, "no reference from the bridge: {:#?}", bridge.lines());

    let ks: Vec<i32> = (10..40).collect();
    let mut got = Vec::new();
    let mut states = Vec::new();
    for &k in &ks {
        sock.send_to(&frame(k), to).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let all = refs.collect_until(&mut got, Duration::from_secs(3), |v| {
        ks.iter().all(|k| v.iter().any(|r| frame_of(r) == *k))
    });
    assert!(
        all,
        "frames missing: {:?}",
        got.iter().map(frame_of).collect::<Vec<_>>()
    );
    carrier.collect_until(&mut states, Duration::from_secs(1), |v| {
        v.iter().any(|s| frame_of(s) == 39)
    });

    for r in got.iter().filter(|r| ks.contains(&frame_of(r))) {
        let k = frame_of(r);
        let (tc, _) = truth(k);
        assert_eq!(r.source, ReferenceSource::Optitrack as u32);
        assert!(
            dist(r.position, tc.translation()) < 1e-6,
            "frame {k}: {:?} vs {:?}",
            r.position,
            tc.translation()
        );
        let dr = tc.rotation_diff(&quat_matrix(r.quaternion_wxyz));
        assert!(dr < 1e-6, "frame {k}: rotation off by {dr}");
        assert!(r.quaternion_wxyz[0] >= 0.0);
    }
    let states: Vec<_> = states
        .iter()
        .filter(|s| ks.contains(&frame_of(s)))
        .collect();
    assert!(
        states.len() >= ks.len() - 1,
        "carrier states: {}",
        states.len()
    );
    for s in states {
        let (_, wt) = truth(frame_of(s));
        assert!(dist(s.position, wt.translation()) < 1e-6);
        assert!(wt.rotation_diff(&quat_matrix(s.quaternion_wxyz)) < 1e-6);
    }

    let (status, lines) = bridge.stop();
    drop((refs, carrier));
    assert!(status.success(), "bridge: {status}, {lines:#?}");
}
