//! The library's references as messages of the set: the camera in T on the reference
//! service, the carrier on the carrier service, each with the latency from the
//! datagram's arrival to its publication.

use bridge::{CarrierState, FixQuality, Quality, Reference, SensorTime, Source};
use hdrhistogram::Histogram;
use nalgebra::{Isometry3, UnitQuaternion};
use shm_config::{
    monotonic_ns, Bus, BusError, Outlet, ReferencePose, ReferenceSource, REF_HAS_SIGMA,
    REF_HAS_VELOCITY, REF_OCCLUDED, REF_POSITION_ONLY,
};

/// The contract's source code of a library source.
pub fn source_code(s: Source) -> ReferenceSource {
    match s {
        Source::Vicon => ReferenceSource::Vicon,
        Source::OptiTrack => ReferenceSource::Optitrack,
        Source::Gps => ReferenceSource::Gps,
    }
}

/// The sensor's own time in ns, where it has one that counts forward.
pub fn sensor_ns(t: Option<SensorTime>, frame_period_s: f64) -> u64 {
    match t {
        // Rounded, not truncated: frame 100 at 0.01 s is 1 s, not 999 999 999 ns.
        Some(SensorTime::ViconFrame(n)) if frame_period_s.is_finite() => {
            (f64::from(n) * frame_period_s * 1e9).round().max(0.0) as u64
        }
        Some(SensorTime::NatNet { timestamp_s, .. }) if timestamp_s.is_finite() => {
            (timestamp_s.max(0.0) * 1e9).round() as u64
        }
        Some(SensorTime::GpsUtc(u)) => u.nanos_of_day,
        _ => 0,
    }
}

fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = bridge::reference::canonical_quaternion(*q);
    [q.w, q.i, q.j, q.k]
}

fn quality_fields(q: &Quality) -> (u32, u32, f32) {
    match *q {
        Quality::Mocap {
            residual_m,
            occluded,
        } => (
            if occluded { REF_OCCLUDED } else { 0 },
            0,
            residual_m.unwrap_or(0.0) as f32,
        ),
        Quality::Gps { fix, hdop } => {
            let nmea = match fix {
                FixQuality::NoFix => 0,
                FixQuality::Estimated => 6,
                FixQuality::Fix2d | FixQuality::Fix3d => 1,
                FixQuality::Differential => 2,
                FixQuality::RtkFixed => 4,
                FixQuality::RtkFloat => 5,
            };
            (0, nmea, hdop.unwrap_or(0.0) as f32)
        }
    }
}

/// The camera in T as a reference message.
pub fn reference_msg(r: &Reference, sequence: u64, frame_period_s: f64) -> ReferencePose {
    let (mut flags, fix, residual) = quality_fields(&r.quality);
    let quaternion_wxyz = match &r.attitude_tc {
        Some(q) => wxyz(q),
        None => {
            flags |= REF_POSITION_ONLY;
            [1.0, 0.0, 0.0, 0.0]
        }
    };
    let mut sigma = [0.0; 6];
    if let Some(s) = r.sigma_position_m {
        flags |= REF_HAS_SIGMA;
        sigma[..3].copy_from_slice(s.as_slice());
        // The attitude of a position-only source is not known at all.
        sigma[3..].fill(std::f64::consts::PI);
    }
    let mut velocity = [0.0; 3];
    if let Some(v) = r.velocity_t {
        flags |= REF_HAS_VELOCITY;
        velocity = v.into();
    }
    ReferencePose {
        sequence,
        // The stream carries no latency figure: the pose is taken to hold on arrival.
        t_ns: r.receive_ns,
        sensor_t_ns: sensor_ns(r.sensor_time, frame_period_s),
        receive_ns: r.receive_ns,
        publish_ns: 0,
        position: r.position_t.into(),
        quaternion_wxyz,
        velocity,
        sigma,
        source: source_code(r.source) as u32,
        flags,
        fix,
        residual,
    }
}

/// T in the mocap world, with the carrier's velocity, as a message of the carrier service.
pub fn carrier_msg(c: &CarrierState, sequence: u64, frame_period_s: f64) -> ReferencePose {
    let (mut flags, fix, residual) = quality_fields(&c.quality);
    let pose: &Isometry3<f64> = &c.pose_world;
    let mut velocity = [0.0; 3];
    if let Some(v) = c.velocity_world {
        flags |= REF_HAS_VELOCITY;
        velocity = v.into();
    }
    ReferencePose {
        sequence,
        t_ns: c.receive_ns,
        sensor_t_ns: sensor_ns(c.sensor_time, frame_period_s),
        receive_ns: c.receive_ns,
        publish_ns: 0,
        position: pose.translation.vector.into(),
        quaternion_wxyz: wxyz(&pose.rotation),
        velocity,
        sigma: [0.0; 6],
        source: source_code(c.source) as u32,
        flags,
        fix,
        residual,
    }
}

/// The two services, the sequence numbers and the receive->publish latency.
pub struct Publisher {
    references: Option<Outlet<ReferencePose>>,
    carrier: Outlet<ReferencePose>,
    sequence: u64,
    carrier_sequence: u64,
    /// Datagram received -> message sent, ns.
    pub latency_ns: Histogram<u64>,
    pub published: u64,
}

impl Publisher {
    /// `references`: also publish the camera poses (not only the carrier).
    pub fn new(bus: &Bus, references: bool) -> Result<Self, BusError> {
        let names = bus.names().clone();
        let references = match references {
            true => Some(Outlet::new(
                bus,
                &bus.references()?,
                &names.reference_event,
            )?),
            false => None,
        };
        Ok(Self {
            references,
            carrier: Outlet::new(bus, &bus.carrier()?, &names.carrier_event)?,
            sequence: 0,
            carrier_sequence: 0,
            latency_ns: Histogram::new_with_bounds(1, 60_000_000_000, 3)
                .expect("static histogram bounds are valid"),
            published: 0,
        })
    }

    fn sent(&mut self, receive_ns: u64, publish_ns: u64) {
        self.published += 1;
        let _ = self
            .latency_ns
            .record(publish_ns.saturating_sub(receive_ns).max(1));
    }

    pub fn reference(&mut self, r: &Reference, frame_period_s: f64) {
        let Some(out) = self.references.as_mut() else {
            return;
        };
        let mut msg = reference_msg(r, self.sequence, frame_period_s);
        msg.publish_ns = monotonic_ns();
        if out.send(msg) {
            self.sequence += 1;
            self.sent(msg.receive_ns, msg.publish_ns);
        }
    }

    pub fn carrier(&mut self, c: &CarrierState, frame_period_s: f64) {
        let mut msg = carrier_msg(c, self.carrier_sequence, frame_period_s);
        msg.publish_ns = monotonic_ns();
        if self.carrier.send(msg) {
            self.carrier_sequence += 1;
            self.sent(msg.receive_ns, msg.publish_ns);
        }
    }
}
