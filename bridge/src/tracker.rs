//! One motion-capture stream followed over time: the configured bodies picked out of
//! each frame by name, the camera in T and the carrier's state made from them.
//!
//! Vicon names its objects; NatNet numbers its rigid bodies and names them in separate
//! model definitions, so a NatNet body is found by its name once the definitions came,
//! or by `#<id>` at any time. A frame that lacks the vehicle gives no reference
//! (counted as an unknown body): the stream goes on with the next frame.

use nalgebra::{Isometry3, Translation3};

use crate::frames::{
    carrier_state, BodyObservation, CarrierVelocityFilter, MocapRig, TargetPlacement,
};
use crate::guard::DropReason;
use crate::natnet::NatNetFrame;
use crate::reference::{CarrierState, Reference, SensorTime, Source};
use crate::vicon::ViconFrame;

/// Time constant of the carrier velocity's low-pass, s: a few mocap frames, short
/// beside the carrier's reversals (a second or more apart).
pub const CARRIER_VELOCITY_TAU_S: f64 = 0.05;
/// A gap in the carrier's poses after which its velocity restarts, s.
pub const CARRIER_MAX_GAP_S: f64 = 0.25;

/// What one frame gave.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tracked {
    /// The camera in T, when the vehicle (and the carrier, if tracked) was in the frame.
    pub reference: Option<Reference>,
    /// The carrier, when it is tracked and was in the frame.
    pub carrier: Option<CarrierState>,
}

/// Follows the vehicle (and carrier) bodies of one stream.
#[derive(Debug, Clone)]
pub struct MocapTracker {
    source: Source,
    rig: MocapRig,
    vehicle: String,
    carrier: Option<String>,
    frame_period_s: f64,
    filter: CarrierVelocityFilter,
}

impl MocapTracker {
    /// `vehicle` and `carrier` are body names (`#<id>` for a NatNet id); the carrier
    /// is only looked for when the rig places the target on a carrier.
    pub fn new(
        source: Source,
        rig: MocapRig,
        vehicle: &str,
        carrier: Option<&str>,
        frame_period_s: f64,
    ) -> Self {
        let carrier = match rig.target {
            TargetPlacement::Carrier(_) => carrier.map(str::to_string),
            TargetPlacement::Surveyed(_) => None,
        };
        Self {
            source,
            rig,
            vehicle: vehicle.to_string(),
            carrier,
            frame_period_s,
            filter: CarrierVelocityFilter::new(CARRIER_VELOCITY_TAU_S, CARRIER_MAX_GAP_S),
        }
    }

    /// The bodies of a Vicon datagram.
    pub fn on_vicon(&mut self, frame: &ViconFrame, receive_ns: u64) -> Result<Tracked, DropReason> {
        let find = |name: &str| {
            frame
                .objects
                .iter()
                .find(|o| o.name.as_str() == name)
                .map(|o| BodyObservation {
                    pose: Isometry3::from_parts(Translation3::from(o.position_m()), o.quaternion()),
                    residual_m: None,
                    occluded: o.is_occluded(),
                })
        };
        let vehicle = find(&self.vehicle);
        let carrier = self.carrier.as_deref().and_then(find);
        let t_s = f64::from(frame.frame_number) * self.frame_period_s;
        self.track(
            vehicle,
            carrier,
            SensorTime::ViconFrame(frame.frame_number),
            t_s,
            receive_ns,
        )
    }

    /// The rigid bodies of a NatNet frame.
    pub fn on_natnet(
        &mut self,
        frame: &NatNetFrame,
        receive_ns: u64,
    ) -> Result<Tracked, DropReason> {
        let find = |name: &str| {
            let body = match name.strip_prefix('#').and_then(|id| id.parse::<i32>().ok()) {
                Some(id) => frame.body(id),
                None => frame.body_named(name),
            };
            body.map(|b| BodyObservation {
                pose: b.pose,
                residual_m: Some(b.mean_marker_error_m),
                occluded: !b.tracking_valid,
            })
        };
        let vehicle = find(&self.vehicle);
        let carrier = self.carrier.as_deref().and_then(find);
        let time = SensorTime::NatNet {
            frame: frame.frame_number,
            timestamp_s: frame.timestamp_s,
        };
        self.track(vehicle, carrier, time, frame.timestamp_s, receive_ns)
    }

    fn track(
        &mut self,
        vehicle: Option<BodyObservation>,
        carrier: Option<BodyObservation>,
        time: SensorTime,
        t_s: f64,
        receive_ns: u64,
    ) -> Result<Tracked, DropReason> {
        let carrier_state = match (&carrier, self.rig.target) {
            // An occluded carrier's pose is stale: it must not enter the velocity.
            (Some(c), TargetPlacement::Carrier(offset)) if !c.occluded => Some(carrier_state(
                self.source,
                Some(time),
                receive_ns,
                t_s,
                c,
                &offset,
                &mut self.filter,
            )),
            _ => None,
        };
        let reference = match &vehicle {
            Some(v) => Some(
                self.rig
                    .reference(self.source, Some(time), receive_ns, v, carrier.as_ref())
                    .map_err(|e| e.reason())?,
            ),
            None => None,
        };
        if reference.is_none() && carrier_state.is_none() {
            return Err(DropReason::UnknownBody);
        }
        Ok(Tracked {
            reference,
            carrier: carrier_state,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vicon::{ObjectName, ViconObject};
    use nalgebra::{UnitQuaternion, Vector3};

    fn rig() -> MocapRig {
        MocapRig {
            body_from_camera: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, -0.05),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            ),
            target: TargetPlacement::Carrier(Isometry3::identity()),
        }
    }

    fn object(name: &str, p: Vector3<f64>, yaw: f64) -> ViconObject {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw).to_rotation_matrix();
        ViconObject::from_pose(ObjectName::new(name).unwrap(), p, &r)
    }

    #[test]
    fn a_vicon_stream_gives_the_camera_over_a_moving_carrier_and_its_velocity() {
        let mut t = MocapTracker::new(Source::Vicon, rig(), "quad", Some("carrier"), 0.01);
        let mut last = Tracked::default();
        for k in 0..20u32 {
            // The carrier moves along Y at 0.3 m/s; the vehicle hovers 0.9 m above it.
            let c = Vector3::new(1.0, 2.0 + 0.3 * f64::from(k) * 0.01, 0.0);
            let frame = ViconFrame {
                frame_number: k,
                objects: vec![
                    object("carrier", c, 0.0),
                    object("quad", c + Vector3::new(0.1575, 0.0597, 0.95), 0.0),
                ],
                ..Default::default()
            };
            last = t.on_vicon(&frame, u64::from(k)).unwrap();
        }
        let r = last.reference.unwrap();
        // The camera hangs 5 cm under the body: 0.90 m above the target.
        assert!((r.position_t - Vector3::new(0.1575, 0.0597, 0.90)).norm() < 1e-6);
        // Level camera of the conventions: optical axis down T's -Z.
        let axis = r.attitude_tc.unwrap() * Vector3::z();
        assert!((axis + Vector3::z()).norm() < 1e-9);
        let v = last.carrier.unwrap().velocity_world.unwrap();
        assert!((v - Vector3::new(0.0, 0.3, 0.0)).norm() < 1e-6, "{v}");
    }

    #[test]
    fn a_frame_without_the_bodies_is_an_unknown_body_and_an_occluded_carrier_gives_no_state() {
        let mut t = MocapTracker::new(Source::Vicon, rig(), "quad", Some("carrier"), 0.01);
        let frame = ViconFrame {
            objects: vec![object("other", Vector3::zeros(), 0.0)],
            ..Default::default()
        };
        assert_eq!(t.on_vicon(&frame, 0), Err(DropReason::UnknownBody));
        // The vehicle alone cannot be placed on a tracked carrier.
        let frame = ViconFrame {
            objects: vec![object("quad", Vector3::new(0.0, 0.0, 1.0), 0.0)],
            ..Default::default()
        };
        assert_eq!(t.on_vicon(&frame, 0), Err(DropReason::UnknownBody));
        let mut occluded = object("carrier", Vector3::zeros(), 0.0);
        occluded.translation_mm = [0.0; 3];
        occluded.euler_xyz_rad = [0.0; 3];
        let frame = ViconFrame {
            objects: vec![occluded, object("quad", Vector3::new(0.0, 0.0, 1.0), 0.0)],
            ..Default::default()
        };
        let out = t.on_vicon(&frame, 0).unwrap();
        assert!(out.carrier.is_none());
        assert!(matches!(
            out.reference.unwrap().quality,
            crate::reference::Quality::Mocap { occluded: true, .. }
        ));
    }
}
