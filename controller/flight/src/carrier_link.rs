//! How the carrier's velocity reaches the controller: handed over directly, or, as on
//! the real system, the carrier's pose encoded as a Vicon Tracker datagram, decoded and
//! differentiated by the bridge's own code (`bridge::vicon`, `bridge::frames`), so a
//! simulated flight exercises the protocol path and its filter lag.

use bridge::frames::CarrierVelocityFilter;
use bridge::vicon::{self, ObjectName, ViconObject};
use nalgebra::{Isometry3, Vector3};

/// Low-pass of the differentiated carrier poses, s (the bridge's order of magnitude).
const FILTER_TAU_S: f64 = 0.02;
/// A gap longer than this restarts the differentiation, s.
const MAX_GAP_S: f64 = 0.1;

/// See the module documentation.
#[derive(Debug, Clone)]
pub enum CarrierLink {
    Direct,
    Vicon {
        filter: CarrierVelocityFilter,
        frame_number: u32,
        datagram: Vec<u8>,
    },
}

impl CarrierLink {
    pub fn new(via_vicon: bool) -> Self {
        if via_vicon {
            Self::Vicon {
                filter: CarrierVelocityFilter::new(FILTER_TAU_S, MAX_GAP_S),
                frame_number: 0,
                datagram: Vec::with_capacity(128),
            }
        } else {
            Self::Direct
        }
    }

    /// The velocity report at `t_ns` for a carrier at `pose_world` moving at
    /// `velocity_world` (W axes); None while the Vicon path has no difference yet or
    /// a datagram failed (counted by the caller as a missing report).
    pub fn report(
        &mut self,
        t_ns: u64,
        pose_world: &Isometry3<f64>,
        velocity_world: Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        match self {
            Self::Direct => Some(velocity_world),
            Self::Vicon {
                filter,
                frame_number,
                datagram,
            } => {
                *frame_number = frame_number.wrapping_add(1);
                let name = ObjectName::new("carrier").ok()?;
                let object = ViconObject::from_pose(
                    name,
                    pose_world.translation.vector,
                    &pose_world.rotation.to_rotation_matrix(),
                );
                datagram.clear();
                vicon::encode(*frame_number, &[object], 0, datagram).ok()?;
                let frame = vicon::decode(datagram).ok()?;
                let received = frame
                    .objects
                    .iter()
                    .find(|o| o.name.as_str() == "carrier")?;
                filter.update(t_ns as f64 * 1e-9, received.position_m())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn vicon_path_recovers_a_constant_velocity() {
        let v = Vector3::new(0.0, 0.3, 0.0);
        let mut link = CarrierLink::new(true);
        let mut last = None;
        for k in 0..50u64 {
            let t = k as f64 * 0.01;
            let pose = Isometry3::from_parts(
                Translation3::from(v * t + Vector3::new(1.0, 2.0, 0.0)),
                Default::default(),
            );
            last = link.report(k * 10_000_000, &pose, v);
        }
        // Positions travel in millimetres as f64: differences are exact to ~1e-9 m.
        assert!((last.unwrap() - v).norm() < 1e-6);
        assert_eq!(
            CarrierLink::new(false).report(0, &Isometry3::identity(), v),
            Some(v)
        );
    }
}
