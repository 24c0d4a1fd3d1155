//! Vicon object stream: round trip, layout against an independent Python
//! sender, every malformed case, and the rotation convention.

use std::process::Command;

use bridge::vicon::{self, ObjectName, ViconError, ViconObject};
use bridge::DropReason;
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

fn obj(name: &str, t: [f64; 3], e: [f64; 3]) -> ViconObject {
    ViconObject {
        name: ObjectName::new(name).unwrap(),
        translation_mm: t,
        euler_xyz_rad: e,
    }
}

fn wire(frame: u32, objs: &[ViconObject], pad: usize) -> Vec<u8> {
    let mut v = Vec::new();
    vicon::encode(frame, objs, pad, &mut v).unwrap();
    v
}

/// The layout written out by hand, independent of the encoder.
fn hand_item(name: &[u8], vals: [f64; 6]) -> Vec<u8> {
    let mut v = vec![0u8, 72, 0];
    let mut n = [0u8; 24];
    n[..name.len()].copy_from_slice(name);
    v.extend_from_slice(&n);
    for x in vals {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v
}

#[test]
fn several_items_and_trailing_padding() {
    let mut d = 7_u32.to_le_bytes().to_vec();
    d.push(2);
    d.extend(hand_item(b"drone", [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]));
    d.extend(hand_item(
        b"carrier_platform_24bytes",
        [-4.0, 5.5, 6.25, -0.1, 0.0, 3.0],
    ));
    d.extend([0u8; 37]);
    let f = vicon::decode(&d).unwrap();
    assert_eq!(f.frame_number, 7);
    assert_eq!(f.objects.len(), 2);
    assert_eq!(f.objects[0].name.as_str(), "drone");
    assert_eq!(f.objects[1].name.as_str(), "carrier_platform_24bytes");
    assert_eq!(f.objects[1].translation_mm, [-4.0, 5.5, 6.25]);
    assert_eq!(f.objects[0].euler_xyz_rad, [0.1, 0.2, 0.3]);
    assert!((f.objects[0].position_m() - Vector3::new(1e-3, 2e-3, 3e-3)).norm() < 1e-15);
}

#[test]
fn python_struct_pack_sender_decodes() {
    let script = r#"
import struct, sys
def item(name, t, r):
    return struct.pack('<BH24s3d3d', 0, 72, name.encode(), *t, *r)
d = struct.pack('<IB', 123456, 3)
d += item('alpha', (1000.5, -2000.25, 300.0), (0.5, -0.25, 1.5))
d += item('beta', (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
d += item('gamma_body', (-1.0, 2.0, -3.0), (3.0, 1.0, -3.0))
d += b'\x00' * 16
sys.stdout.buffer.write(d)
"#;
    let out = match Command::new("python3").arg("-c").arg(script).output() {
        Ok(o) if o.status.success() => o.stdout,
        _ => {
            println!("SKIPPED python_struct_pack_sender_decodes: python3 not available");
            return;
        }
    };
    let f = vicon::decode(&out).unwrap();
    assert_eq!(f.frame_number, 123456);
    let names: Vec<&str> = f.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["alpha", "beta", "gamma_body"]);
    assert_eq!(f.objects[0].translation_mm, [1000.5, -2000.25, 300.0]);
    assert_eq!(f.objects[0].euler_xyz_rad, [0.5, -0.25, 1.5]);
    assert_eq!(f.objects[2].euler_xyz_rad, [3.0, 1.0, -3.0]);
    // The encoder writes the same bytes as struct.pack.
    let objs = [
        obj("alpha", [1000.5, -2000.25, 300.0], [0.5, -0.25, 1.5]),
        obj("beta", [0.0, 0.0, 1.0], [0.0; 3]),
        obj("gamma_body", [-1.0, 2.0, -3.0], [3.0, 1.0, -3.0]),
    ];
    assert_eq!(wire(123456, &objs, 16), out);
}

#[test]
fn malformed_datagrams_are_refused_with_their_reason() {
    let good = wire(
        1,
        &[obj("a", [1.0; 3], [0.1; 3]), obj("b", [2.0; 3], [0.2; 3])],
        0,
    );
    // Truncated: header, and inside the second item.
    for n in [0, 4, good.len() - 1, 5 + 75 + 2] {
        let e = vicon::decode(&good[..n]).unwrap_err();
        assert!(
            matches!(
                e,
                ViconError::Truncated { .. } | ViconError::AbsurdCount { .. }
            ),
            "{n}: {e:?}"
        );
    }
    assert_eq!(
        vicon::decode(&good[..good.len() - 1]).unwrap_err().reason(),
        DropReason::Truncated
    );
    // Oversized.
    let big = vec![0u8; vicon::MAX_DATAGRAM_LEN + 1];
    assert_eq!(
        vicon::decode(&big).unwrap_err().reason(),
        DropReason::Oversized
    );
    // Wrong item size: 71 and 73 declared.
    for size in [71u16, 73] {
        let mut d = good.clone();
        d[6..8].copy_from_slice(&size.to_le_bytes());
        assert_eq!(
            vicon::decode(&d).unwrap_err(),
            ViconError::WrongItemSize { size }
        );
    }
    // Absurd count: 255 items declared in a 2-item datagram.
    let mut d = good.clone();
    d[4] = 255;
    assert_eq!(
        vicon::decode(&d).unwrap_err().reason(),
        DropReason::AbsurdCount
    );
    // Non-UTF-8 name.
    let mut d = good.clone();
    d[8] = 0xFF;
    assert_eq!(vicon::decode(&d).unwrap_err(), ViconError::BadName);
}

#[test]
fn non_finite_objects_are_dropped_and_counted_others_kept() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let d = wire(
            3,
            &[
                obj("a", [bad, 0.0, 0.0], [0.0; 3]),
                obj("b", [1.0; 3], [0.0, 0.0, bad]),
                obj("c", [5.0; 3], [0.0; 3]),
            ],
            0,
        );
        let f = vicon::decode(&d).unwrap();
        assert_eq!(f.non_finite, 2);
        assert_eq!(f.objects.len(), 1);
        assert_eq!(f.objects[0].name.as_str(), "c");
    }
}

#[test]
fn unknown_item_ids_are_skipped_by_size() {
    let mut d = 9_u32.to_le_bytes().to_vec();
    d.push(2);
    d.extend([5u8, 4, 0, 1, 2, 3, 4]);
    d.extend(hand_item(b"x", [1.0; 6]));
    let f = vicon::decode(&d).unwrap();
    assert_eq!(f.unknown_items, 1);
    assert_eq!(f.objects.len(), 1);
}

#[test]
fn encoder_refuses_what_the_wire_cannot_carry() {
    assert!(ObjectName::new("this_name_is_twenty_five_").is_err());
    assert!(ObjectName::new("nul\0").is_err());
    let many = vec![obj("a", [0.0; 3], [0.0; 3]); 256];
    assert!(matches!(
        vicon::encode(0, &many, 0, &mut Vec::new()),
        Err(ViconError::AbsurdCount { .. })
    ));
}

#[test]
fn occlusion_is_all_zero() {
    assert!(obj("a", [0.0; 3], [0.0; 3]).is_occluded());
    assert!(!obj("a", [0.0, 0.0, 1e-9], [0.0; 3]).is_occluded());
}

/// `Rx(a) Ry(b) Rz(c)` written out element by element (independent of
/// nalgebra's composition).
fn closed_form(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    let (sc, cc) = c.sin_cos();
    [
        [cb * cc, -cb * sc, sb],
        [ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb],
        [sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb],
    ]
}

proptest! {
    #[test]
    fn euler_xyz_is_rx_ry_rz_and_round_trips(a in -3.1f64..3.1, b in -1.55f64..1.55, c in -3.1f64..3.1) {
        let r = vicon::rotation_from_euler_xyz(a, b, c);
        let m = closed_form(a, b, c);
        for (i, row) in m.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                prop_assert!((r[(i, j)] - v).abs() < 1e-14);
            }
        }
        let q = obj("q", [0.0; 3], [a, b, c]).quaternion();
        let qm = q.to_rotation_matrix();
        for (i, row) in m.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                prop_assert!((qm[(i, j)] - v).abs() < 1e-14);
            }
        }
        let [a2, b2, c2] = vicon::euler_xyz_from_rotation(&r);
        prop_assert!((a2 - a).abs() < 1e-12 && (b2 - b).abs() < 1e-12 && (c2 - c).abs() < 1e-12,
            "{a} {b} {c} -> {a2} {b2} {c2}");
    }

    #[test]
    fn any_rotation_survives_angles(ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, ang in -3.1f64..3.1) {
        let axis = Vector3::new(ax, ay, az);
        prop_assume!(axis.norm() > 1e-3);
        let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), ang);
        let [a, b, c] = vicon::euler_xyz_from_rotation(&r);
        let back = vicon::rotation_from_euler_xyz(a, b, c);
        prop_assert!((back.matrix() - r.matrix()).norm() < 1e-12);
    }

    #[test]
    fn encode_decode_round_trip(frame in any::<u32>(), pad in 0usize..64,
        objs in prop::collection::vec(("[a-z_0-9]{0,24}", prop::array::uniform3(-1e7f64..1e7), prop::array::uniform3(-4.0f64..4.0)), 0..20)) {
        let objs: Vec<ViconObject> = objs.iter().map(|(n, t, e)| obj(n, *t, *e)).collect();
        let f = vicon::decode(&wire(frame, &objs, pad)).unwrap();
        prop_assert_eq!(f.frame_number, frame);
        prop_assert_eq!(f.objects, objs);
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
        let _ = vicon::decode(&bytes);
    }

    #[test]
    fn mutated_datagrams_never_panic(flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..8), cut in any::<usize>()) {
        let mut d = wire(42, &[obj("a", [1.0; 3], [0.1; 3]), obj("b", [2.0; 3], [0.2; 3])], 8);
        for (i, v) in flips {
            let n = d.len();
            d[i % n] = v;
        }
        d.truncate(cut % (d.len() + 1));
        if let Ok(f) = vicon::decode(&d) {
            prop_assert!(f.objects.iter().all(|o| o.is_finite()));
        }
    }
}
