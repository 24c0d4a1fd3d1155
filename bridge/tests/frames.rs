//! Frame transforms against independently composed truth, and GPS to T
//! against pymap3d.

use std::process::Command;

use bridge::frames::{
    carrier_state, heading_from_bearing, BodyObservation, CarrierVelocityFilter, GpsRig, GpsSite,
    MocapRig, TargetPlacement,
};
use bridge::geodesy::Geodetic;
use bridge::gps::{GpsFix, PositionSigma};
use bridge::{FixQuality, Quality, Source};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn iso(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_scaled_axis(Vector3::from(r)),
    )
}

/// The homogeneous 4x4 matrix of a pose, built from its rotation matrix.
fn h(p: &Isometry3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(p.rotation.to_rotation_matrix().matrix());
    m.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&p.translation.vector);
    m
}

/// Inverse of a rigid 4x4 by its closed form [R^T, -R^T t].
fn h_inv(m: &Matrix4<f64>) -> Matrix4<f64> {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
    let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into();
    let mut o = Matrix4::identity();
    o.fixed_view_mut::<3, 3>(0, 0).copy_from(&r.transpose());
    o.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&(-(r.transpose() * t)));
    o
}

fn obs(pose: Isometry3<f64>) -> BodyObservation {
    BodyObservation {
        pose,
        residual_m: Some(0.001),
        occluded: false,
    }
}

fn arr() -> impl Strategy<Value = [f64; 3]> {
    prop::array::uniform3(-5.0f64..5.0)
}
fn rot() -> impl Strategy<Value = [f64; 3]> {
    prop::array::uniform3(-1.8f64..1.8)
}

proptest! {
    #[test]
    fn carrier_relative_pose_matches_composed_truth(vt in arr(), vr in rot(), ct in arr(), cr in rot(), mt in arr(), mr in rot(), ot in arr(), or in rot()) {
        let (vehicle, carrier, mount, offset) = (iso(vt, vr), iso(ct, cr), iso(mt, mr), iso(ot, or));
        let rig = MocapRig { body_from_camera: mount, target: TargetPlacement::Carrier(offset) };
        let r = rig.reference(Source::Vicon, None, 5, &obs(vehicle), Some(&obs(carrier))).unwrap();
        let camera_world = h(&vehicle) * h(&mount);
        let target_world = h(&carrier) * h(&offset);
        let expected = h_inv(&target_world) * camera_world;
        let p: Vector3<f64> = expected.fixed_view::<3, 1>(0, 3).into();
        prop_assert!((r.position_t - p).norm() < 1e-9);
        let rm: Matrix3<f64> = expected.fixed_view::<3, 3>(0, 0).into();
        let q = r.attitude_tc.unwrap();
        prop_assert!(q.w >= 0.0);
        prop_assert!((q.to_rotation_matrix().matrix() - rm).norm() < 1e-9);
    }

    #[test]
    fn surveyed_target_matches_composed_truth(vt in arr(), vr in rot(), mt in arr(), mr in rot(), st in arr(), sr in rot()) {
        let (vehicle, mount, survey) = (iso(vt, vr), iso(mt, mr), iso(st, sr));
        let rig = MocapRig { body_from_camera: mount, target: TargetPlacement::Surveyed(survey) };
        let r = rig.reference(Source::OptiTrack, None, 0, &obs(vehicle), None).unwrap();
        let expected = h_inv(&h(&survey)) * h(&vehicle) * h(&mount);
        let p: Vector3<f64> = expected.fixed_view::<3, 1>(0, 3).into();
        prop_assert!((r.position_t - p).norm() < 1e-9);
    }
}

#[test]
fn carrier_placement_needs_the_carrier_and_reports_occlusion() {
    let rig = MocapRig {
        body_from_camera: Isometry3::identity(),
        target: TargetPlacement::Carrier(Isometry3::identity()),
    };
    let v = obs(Isometry3::identity());
    assert_eq!(
        rig.reference(Source::Vicon, None, 0, &v, None)
            .unwrap_err()
            .reason(),
        bridge::DropReason::UnknownBody
    );
    let mut c = obs(Isometry3::translation(1.0, 0.0, 0.0));
    c.occluded = true;
    c.residual_m = Some(0.004);
    let r = rig.reference(Source::Vicon, None, 0, &v, Some(&c)).unwrap();
    assert_eq!(
        r.quality,
        Quality::Mocap {
            residual_m: Some(0.004),
            occluded: true
        }
    );
    assert!((r.position_t - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
}

#[test]
fn carrier_velocity_of_constant_motion_is_exact_and_resets_after_gap() {
    let v = Vector3::new(1.5, -0.5, 0.1);
    let w = 0.3; // rad/s yaw of the carrier; the offset point moves on a circle
    let offset = Isometry3::translation(0.0, 0.0, 0.0);
    let mut f = CarrierVelocityFilter::new(0.05, 0.5);
    let mut last = None;
    for k in 0..50 {
        let t = k as f64 * 0.01;
        let pose = Isometry3::from_parts(
            Translation3::from(v * t),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), w * t),
        );
        let s = carrier_state(Source::Vicon, None, k, t, &obs(pose), &offset, &mut f);
        assert!((s.pose_world.translation.vector - v * t).norm() < 1e-12);
        last = s.velocity_world;
        if k == 0 {
            assert_eq!(last, None);
        }
    }
    assert!((last.unwrap() - v).norm() < 1e-9, "{last:?}");
    // Duplicate time: ignored. Gap: restart.
    assert_eq!(f.update(0.49, Vector3::zeros()), last);
    assert_eq!(f.update(2.0, Vector3::zeros()), None);
}

#[test]
fn heading_convention() {
    let o = Geodetic::from_degrees(45.0, 7.0, 300.0);
    // X of T points North: heading 90 deg from East (bearing 0).
    let site = GpsSite::new(o, heading_from_bearing(0.0));
    let p = site.enu_to_target(&Vector3::new(0.0, 10.0, 1.0)); // 10 m North, 1 m up
    assert!((p - Vector3::new(10.0, 0.0, 1.0)).norm() < 1e-12);
    let p = site.enu_to_target(&Vector3::new(10.0, 0.0, 0.0)); // East is -Y
    assert!((p - Vector3::new(0.0, -10.0, 0.0)).norm() < 1e-12);
}

fn fix(lat: f64, lon: f64, h: f64) -> GpsFix {
    GpsFix {
        time: None,
        lat_deg: lat,
        lon_deg: lon,
        height_ellipsoid_m: Some(h),
        altitude_msl_m: None,
        geoid_separation_m: None,
        fix: FixQuality::RtkFixed,
        hdop: Some(0.7),
        satellites: None,
        sigma: None,
    }
}

#[test]
fn gps_lever_arm_and_sigmas() {
    let o = Geodetic::from_degrees(45.0, 7.0, 300.0);
    let rig = GpsRig {
        site: GpsSite::new(o, 0.0), // T = ENU
        body_antenna_m: Vector3::new(0.0, 0.0, -0.2),
        body_from_camera: Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 0.05),
            UnitQuaternion::identity(),
        ),
    };
    let mut f = fix(45.0, 7.0, 310.0);
    f.sigma = Some(PositionSigma {
        lat_m: 0.02,
        lon_m: 0.01,
        alt_m: Some(0.03),
    });
    let no_att = rig.reference(&f, None, 1).unwrap();
    assert!((no_att.position_t - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-6);
    assert_eq!(no_att.attitude_tc, None);
    let s = no_att.sigma_position_m.unwrap();
    assert!((s - Vector3::new(0.01, 0.02, 0.03)).norm() < 1e-12);
    // Vehicle yawed 90 deg in T: body x -> T y. Lever (0.1, 0, 0.25) -> (0, 0.1, 0.25).
    let r_tb = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    let att = rig.reference(&f, Some(r_tb), 1).unwrap();
    assert!((att.position_t - Vector3::new(0.0, 0.1, 10.25)).norm() < 1e-6);
    assert!(att.attitude_tc.unwrap().angle_to(&r_tb) < 1e-12);
    let mut f2 = f;
    f2.fix = FixQuality::Fix2d;
    assert!(rig.reference(&f2, None, 1).is_err());
    f2.fix = FixQuality::Fix3d;
    f2.height_ellipsoid_m = None;
    assert!(rig.reference(&f2, None, 1).is_err());
}

#[test]
fn gps_to_target_agrees_with_pymap3d_to_1mm() {
    let (lat0, lon0, h0) = (42.3601, -71.0942, 12.5);
    let heading = 0.6_f64; // rad from East, CCW
    let mut pts = Vec::new();
    for i in -3..=3 {
        for j in -3..=3 {
            for k in [-20.0, 0.0, 35.0] {
                // up to ~500 m each way: a 1 km grid
                pts.push((
                    lat0 + f64::from(i) * 0.0015,
                    lon0 + f64::from(j) * 0.002,
                    h0 + k,
                ));
            }
        }
    }
    let list: Vec<String> = pts
        .iter()
        .map(|(a, b, c)| format!("({a:.10},{b:.10},{c:.6})"))
        .collect();
    let script = format!(
        "import pymap3d\nfor la, lo, h in [{}]:\n    e, n, u = pymap3d.geodetic2enu(la, lo, h, {lat0}, {lon0}, {h0})\n    print(repr(float(e)), repr(float(n)), repr(float(u)))\n",
        list.join(",")
    );
    let out = match Command::new("python3").arg("-c").arg(&script).output() {
        Ok(o) if o.status.success() => String::from_utf8(o.stdout).unwrap(),
        Ok(o) => {
            println!(
                "SKIPPED gps_to_target_agrees_with_pymap3d_to_1mm: pymap3d not importable ({})",
                String::from_utf8_lossy(&o.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            );
            return;
        }
        Err(_) => {
            println!("SKIPPED gps_to_target_agrees_with_pymap3d_to_1mm: python3 not found");
            return;
        }
    };
    let site = GpsSite::new(Geodetic::from_degrees(lat0, lon0, h0), heading);
    let rig = GpsRig {
        site,
        body_antenna_m: Vector3::zeros(),
        body_from_camera: Isometry3::identity(),
    };
    let r_enu_t = Rotation3::from_axis_angle(&Vector3::z_axis(), heading);
    let mut n = 0;
    let mut max_err: f64 = 0.0;
    for (line, &(la, lo, hh)) in out.lines().zip(&pts) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        let enu_truth = Vector3::new(v[0], v[1], v[2]);
        let expect_t = r_enu_t.inverse() * enu_truth;
        let got = rig.reference(&fix(la, lo, hh), None, 0).unwrap().position_t;
        max_err = max_err.max((got - expect_t).norm());
        n += 1;
    }
    assert_eq!(n, pts.len());
    println!("pymap3d: {n} points, max |T error| = {max_err:.3e} m");
    assert!(max_err < 1e-3);
}
