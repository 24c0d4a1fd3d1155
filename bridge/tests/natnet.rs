//! NatNet adapter against the `natnet` crate's synthetic server: real wire
//! datagrams in, the bodies the server was given out.

use bridge::natnet::{NatNetAdapter, NatNetUpdate, UpAxis};
use bridge::DropReason;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use natnet::{DataSet, ModelDef, PlannedBody, RigidBodyDef, SyntheticServer, Version};
use proptest::prelude::*;

const VERSIONS: [Version; 3] = [
    Version::new(3, 0, 0, 0),
    Version::new(4, 0, 0, 0),
    Version::V4_1,
];

fn model(ids_names: &[(i32, &str)]) -> ModelDef {
    ModelDef {
        datasets: ids_names
            .iter()
            .map(|&(id, name)| {
                DataSet::RigidBody(RigidBodyDef {
                    name: name.into(),
                    id,
                    parent_id: -1,
                    offset: [0.0; 3],
                    tail: 0i32.to_le_bytes().to_vec(), // no markers
                })
            })
            .collect(),
    }
}

fn frame(update: NatNetUpdate) -> bridge::natnet::NatNetFrame {
    match update {
        NatNetUpdate::Frame(f) => f,
        other => panic!("expected a frame, got {other:?}"),
    }
}

#[test]
fn synthetic_frames_give_the_planned_bodies_with_names() {
    for v in VERSIONS {
        let server = SyntheticServer::new(v, 1_000_000);
        let mut a = NatNetAdapter::new(v, UpAxis::Z).unwrap();
        let md = server
            .model_def_datagram(&model(&[(3, "drone"), (9, "carrier")]))
            .unwrap();
        assert_eq!(a.ingest(&md).unwrap(), NatNetUpdate::Models(2));
        let q = [0.1f32, -0.2, 0.3, 0.927_361_85]; // x y z w, unit
        let mut dropped = PlannedBody::dropout(9);
        dropped.position = [0.5, 0.5, 0.5];
        let bodies = [
            PlannedBody {
                mean_marker_error: 0.0012,
                ..PlannedBody::tracked(3, [1.25, -0.5, 2.0], q)
            },
            dropped,
            PlannedBody::tracked(11, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]),
        ];
        let dg = server.datagram(77, 12.5, &bodies).unwrap();
        let f = frame(a.ingest(&dg).unwrap());
        assert_eq!(f.frame_number, 77);
        assert!((f.timestamp_s - 12.5).abs() < 1e-9, "{v}");
        assert_eq!(f.bodies.len(), 3);
        let d = f.body_named("drone").unwrap();
        assert_eq!(d.id, 3);
        assert!(d.tracking_valid);
        assert!((d.mean_marker_error_m - 0.0012).abs() < 1e-7);
        assert!((d.pose.translation.vector - Vector3::new(1.25, -0.5, 2.0)).norm() < 1e-6);
        let expect = UnitQuaternion::from_quaternion(Quaternion::new(0.927_361_85, 0.1, -0.2, 0.3));
        assert!(d.pose.rotation.angle_to(&expect) < 1e-6);
        let c = f.body(9).unwrap();
        assert_eq!(c.name.as_deref(), Some("carrier"));
        assert!(!c.tracking_valid, "dropout must read as occluded");
        assert_eq!(f.body(11).unwrap().name, None, "no model def for 11");
    }
}

#[test]
fn y_up_stream_is_turned_to_z_up() {
    let v = Version::V4_1;
    let server = SyntheticServer::new(v, 1_000_000);
    let mut a = NatNetAdapter::new(v, UpAxis::Y).unwrap();
    // 90 degrees about Motive's up (y) axis.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let dg = server
        .datagram(
            1,
            0.0,
            &[PlannedBody::tracked(1, [1.0, 2.0, 3.0], [0.0, h, 0.0, h])],
        )
        .unwrap();
    let b = frame(a.ingest(&dg).unwrap()).bodies[0].clone();
    // Motive (x, y up, z) -> world (x, -z, z = y).
    assert!((b.pose.translation.vector - Vector3::new(1.0, -3.0, 2.0)).norm() < 1e-6);
    // Body x axis: rotated about y up by 90 deg -> Motive (0, 0, -1) -> world (0, 1, 0).
    let bx = b.pose.rotation * Vector3::x();
    assert!((bx - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-6, "{bx}");
    // Up stays up: the body's Motive-y axis maps to world z.
    let by = b.pose.rotation * Vector3::y();
    assert!((by - Vector3::z()).norm() < 1e-6);
}

#[test]
fn non_finite_bodies_are_dropped_and_counted() {
    let v = Version::V4_1;
    let server = SyntheticServer::new(v, 1_000_000);
    let mut a = NatNetAdapter::new(v, UpAxis::Z).unwrap();
    let dg = server
        .datagram(
            1,
            0.0,
            &[
                PlannedBody::tracked(1, [f32::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
                PlannedBody::tracked(2, [0.0; 3], [0.0, 0.0, 0.0, 0.0]),
                PlannedBody::tracked(3, [0.0; 3], [0.0, 0.0, 0.0, 1.0]),
            ],
        )
        .unwrap();
    let f = frame(a.ingest(&dg).unwrap());
    assert_eq!(f.non_finite, 2);
    assert_eq!(f.bodies.len(), 1);
    assert_eq!(f.bodies[0].id, 3);
}

#[test]
fn truncated_and_oversized_are_refused() {
    let v = Version::V4_1;
    let server = SyntheticServer::new(v, 1_000_000);
    let mut a = NatNetAdapter::new(v, UpAxis::Z).unwrap();
    let dg = server
        .datagram(
            1,
            0.0,
            &[PlannedBody::tracked(1, [0.0; 3], [0.0, 0.0, 0.0, 1.0])],
        )
        .unwrap();
    let e = a.ingest(&dg[..dg.len() - 6]).unwrap_err();
    assert!(
        matches!(
            e.reason(),
            DropReason::Truncated | DropReason::Malformed | DropReason::AbsurdCount
        ),
        "{e:?}"
    );
    assert_eq!(
        a.ingest(&[1u8]).unwrap_err().reason(),
        DropReason::Truncated
    );
    let big = vec![0u8; bridge::natnet::MAX_DATAGRAM_LEN + 1];
    assert_eq!(a.ingest(&big).unwrap_err().reason(), DropReason::Oversized);
}

#[test]
fn over_real_loopback_udp() {
    use std::net::UdpSocket;
    let v = Version::V4_1;
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let server = SyntheticServer::new(v, 1_000_000);
    let dg = server
        .datagram(
            5,
            1.0,
            &[PlannedBody::tracked(
                4,
                [0.1, 0.2, 0.3],
                [0.0, 0.0, 0.0, 1.0],
            )],
        )
        .unwrap();
    tx.send_to(&dg, rx.local_addr().unwrap()).unwrap();
    rx.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .unwrap();
    let mut buf = vec![0u8; 70_000];
    let (n, peer) = rx.recv_from(&mut buf).unwrap();
    let allow = bridge::AllowList::new([std::net::Ipv4Addr::LOCALHOST.into()]);
    assert!(allow.permits(peer));
    let mut a = NatNetAdapter::new(v, UpAxis::Z).unwrap();
    let f = frame(a.ingest(&buf[..n]).unwrap());
    assert_eq!(f.bodies[0].id, 4);
    assert!((f.bodies[0].pose.translation.vector - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-6);
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..1500)) {
        let mut a = NatNetAdapter::new(Version::V4_1, UpAxis::Y).unwrap();
        let _ = a.ingest(&bytes);
    }

    #[test]
    fn mutated_frames_never_panic(flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..8), cut in any::<usize>(), vi in 0usize..3) {
        let v = VERSIONS[vi];
        let server = SyntheticServer::new(v, 1_000_000);
        let mut d = server.datagram(3, 0.5, &[PlannedBody::tracked(1, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]), PlannedBody::dropout(2)]).unwrap();
        for (i, b) in flips {
            let n = d.len();
            d[i % n] = b;
        }
        d.truncate(cut % (d.len() + 1));
        let mut a = NatNetAdapter::new(v, UpAxis::Y).unwrap();
        if let Ok(NatNetUpdate::Frame(f)) = a.ingest(&d) {
            for b in &f.bodies {
                prop_assert!(b.pose.translation.vector.iter().all(|x| x.is_finite()));
                prop_assert!(b.pose.rotation.coords.iter().all(|x| x.is_finite()));
            }
        }
    }

    #[test]
    fn random_poses_round_trip(x in -10.0f32..10.0, y in -10.0f32..10.0, z in -10.0f32..10.0,
        qx in -1.0f32..1.0, qy in -1.0f32..1.0, qz in -1.0f32..1.0, qw in -1.0f32..1.0, id in any::<i32>()) {
        let n = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        prop_assume!(n > 0.1);
        let q = [qx / n, qy / n, qz / n, qw / n];
        let server = SyntheticServer::new(Version::V4_1, 1_000_000);
        let dg = server.datagram(1, 0.0, &[PlannedBody::tracked(id, [x, y, z], q)]).unwrap();
        let mut a = NatNetAdapter::new(Version::V4_1, UpAxis::Z).unwrap();
        let f = frame(a.ingest(&dg).unwrap());
        let b = &f.bodies[0];
        prop_assert_eq!(b.id, id);
        prop_assert!((b.pose.translation.vector - Vector3::new(f64::from(x), f64::from(y), f64::from(z))).norm() < 1e-5);
        let expect = UnitQuaternion::from_quaternion(Quaternion::new(f64::from(q[3]), f64::from(q[0]), f64::from(q[1]), f64::from(q[2])));
        prop_assert!(b.pose.rotation.angle_to(&expect) < 1e-5);
    }
}
