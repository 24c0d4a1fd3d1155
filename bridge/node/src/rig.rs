//! From the `[bridge]` tables of the system config to the library's rigs and trackers.

use bridge::frames::{GpsRig, GpsSite, MocapRig, TargetPlacement};
use bridge::geodesy::Geodetic;
use bridge::natnet::{NatNetAdapter, UpAxis};
use bridge::tracker::MocapTracker;
use bridge::Source;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use shm_config::config::{GpsInput, MocapInput, Placement};

/// A placement of the config as an isometry (the config checked the quaternion).
pub fn isometry(p: &Placement) -> Isometry3<f64> {
    let [w, x, y, z] = p.rotation_wxyz;
    Isometry3::from_parts(
        Translation3::new(p.position[0], p.position[1], p.position[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

/// The tracker of one mocap input.
pub fn tracker(source: Source, m: &MocapInput) -> MocapTracker {
    let target = match (&m.carrier_body, &m.target_in_world) {
        (Some(_), _) => TargetPlacement::Carrier(isometry(&m.target_in_carrier)),
        (None, Some(t)) => TargetPlacement::Surveyed(isometry(t)),
        // The config refuses an input with neither; the origin is a safe reading.
        (None, None) => TargetPlacement::Surveyed(Isometry3::identity()),
    };
    let rig = MocapRig {
        body_from_camera: isometry(&m.camera_in_body),
        target,
    };
    MocapTracker::new(
        source,
        rig,
        &m.vehicle_body,
        m.carrier_body.as_deref(),
        m.frame_period_s,
    )
}

/// The NatNet decoder of an OptiTrack input.
pub fn natnet(m: &MocapInput) -> anyhow::Result<NatNetAdapter> {
    let [major, minor] = m.natnet_version;
    let up = if m.up_axis == "z" {
        UpAxis::Z
    } else {
        UpAxis::Y
    };
    NatNetAdapter::new(natnet::Version::new(major, minor, 0, 0), up)
        .map_err(|e| anyhow::anyhow!("bridge.optitrack: {e}"))
}

/// The GPS rig: the target's survey and the antenna and camera on the vehicle.
pub fn gps(g: &GpsInput) -> GpsRig {
    let [lat, lon, h] = g.origin;
    let heading = bridge::frames::heading_from_bearing(g.heading_deg.to_radians());
    GpsRig {
        site: GpsSite::new(Geodetic::from_degrees(lat, lon, h), heading),
        body_antenna_m: Vector3::from(g.antenna_in_body.position),
        body_from_camera: isometry(&g.camera_in_body),
    }
}
