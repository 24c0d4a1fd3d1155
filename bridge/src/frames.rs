//! From what a tracker measures to the camera in the target frame T.
//!
//! Mocap: the tracker gives `world_from_body` for the vehicle (and, on a moving
//! carrier, for the carrier). The camera is `world_from_camera = vehicle *
//! body_from_camera` (the mounting R_BC, t_BC); the target is either surveyed
//! (`world_from_target` configured) or `carrier * carrier_from_target` (the
//! rigid body's origin to light B, axes of T). The output is
//! `target_from_camera = world_from_target^-1 * world_from_camera`: position p
//! and R_TC of CONVENTIONS.md.
//!
//! GPS: the antenna's geodetic fix goes to ENU about the target's surveyed
//! origin, then to T by its heading. **Heading convention:** the angle of T's X
//! axis from East, counter-clockwise seen from above (about Up), radians; so
//! `X_T = (cos h, sin h, 0)` in ENU and T's Z is Up (the target lies level).
//! North-clockwise bearings convert with [`heading_from_bearing`].

use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::geodesy::{EnuFrame, Geodetic};
use crate::gps::GpsFix;
use crate::guard::DropReason;
use crate::reference::{
    canonical_quaternion, CarrierState, Quality, Reference, SensorTime, Source,
};

/// Why no reference could be formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum FrameError {
    /// A configured body (vehicle or carrier) is not in the frame.
    #[error("a configured body is missing from the frame")]
    MissingBody,
    /// The fix has no usable 3-D position (no ellipsoidal height, 2-D fix, bad
    /// latitude).
    #[error("the GPS fix has no 3-D position")]
    NoFix,
    /// A non-finite number in a pose or fix.
    #[error("non-finite input")]
    NonFinite,
}

impl FrameError {
    /// The drop counter this error goes to.
    pub const fn reason(self) -> DropReason {
        match self {
            FrameError::MissingBody => DropReason::UnknownBody,
            FrameError::NoFix => DropReason::NoFix,
            FrameError::NonFinite => DropReason::NonFinite,
        }
    }
}

/// A rigid body as a tracker saw it: pose and quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyObservation {
    /// `world_from_body`, metres.
    pub pose: Isometry3<f64>,
    /// Tracker residual, metres, if the protocol has one.
    pub residual_m: Option<f64>,
    /// Reported occluded / untracked.
    pub occluded: bool,
}

/// Where the target is in the mocap world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetPlacement {
    /// Fixed and surveyed: `world_from_target`.
    Surveyed(Isometry3<f64>),
    /// On a carrier tracked as its own rigid body: `carrier_from_target`.
    Carrier(Isometry3<f64>),
}

/// `target_from_camera = world_from_target^-1 * world_from_body * body_from_camera`.
pub fn camera_in_target(
    world_from_target: &Isometry3<f64>,
    world_from_body: &Isometry3<f64>,
    body_from_camera: &Isometry3<f64>,
) -> Isometry3<f64> {
    world_from_target.inv_mul(&(world_from_body * body_from_camera))
}

/// The mocap installation: how the camera sits on the vehicle body, and where
/// the target is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapRig {
    /// `body_from_camera`: R_BC, t_BC (the camera in the vehicle body frame).
    pub body_from_camera: Isometry3<f64>,
    /// The target's placement.
    pub target: TargetPlacement,
}

fn finite_iso(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

impl MocapRig {
    /// `world_from_target`, from the survey or the carrier's observation.
    pub fn world_from_target(
        &self,
        carrier: Option<&BodyObservation>,
    ) -> Result<Isometry3<f64>, FrameError> {
        match self.target {
            TargetPlacement::Surveyed(t) => Ok(t),
            TargetPlacement::Carrier(off) => Ok(carrier.ok_or(FrameError::MissingBody)?.pose * off),
        }
    }

    /// The camera in T from one mocap frame. `carrier` is needed (and only
    /// used) for a carrier placement. The quality is occluded if either body
    /// is, with the larger residual.
    pub fn reference(
        &self,
        source: Source,
        sensor_time: Option<SensorTime>,
        receive_ns: u64,
        vehicle: &BodyObservation,
        carrier: Option<&BodyObservation>,
    ) -> Result<Reference, FrameError> {
        let world_from_target = self.world_from_target(carrier)?;
        if !finite_iso(&vehicle.pose) || !finite_iso(&world_from_target) {
            return Err(FrameError::NonFinite);
        }
        let t_c = camera_in_target(&world_from_target, &vehicle.pose, &self.body_from_camera);
        let carrier = carrier.filter(|_| matches!(self.target, TargetPlacement::Carrier(_)));
        let residual_m = match (vehicle.residual_m, carrier.and_then(|c| c.residual_m)) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        Ok(Reference {
            source,
            sensor_time,
            receive_ns,
            position_t: t_c.translation.vector,
            attitude_tc: Some(canonical_quaternion(t_c.rotation)),
            velocity_t: None,
            sigma_position_m: None,
            quality: Quality::Mocap {
                residual_m,
                occluded: vehicle.occluded || carrier.is_some_and(|c| c.occluded),
            },
        })
    }
}

/// The carrier's velocity by differencing consecutive poses with their sensor
/// times, smoothed by a first-order low-pass of time constant `tau_s` (the
/// difference of two mocap poses at 100+ Hz is dominated by their noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarrierVelocityFilter {
    tau_s: f64,
    max_gap_s: f64,
    last: Option<(f64, Vector3<f64>)>,
    velocity: Option<Vector3<f64>>,
}

impl CarrierVelocityFilter {
    /// A filter with time constant `tau_s` (0 = raw differences) that restarts
    /// after a gap longer than `max_gap_s` (stale history must not be averaged
    /// into a new track).
    pub fn new(tau_s: f64, max_gap_s: f64) -> Self {
        Self {
            tau_s: if tau_s.is_finite() {
                tau_s.max(0.0)
            } else {
                0.0
            },
            max_gap_s,
            last: None,
            velocity: None,
        }
    }

    /// The current estimate.
    pub fn velocity(&self) -> Option<Vector3<f64>> {
        self.velocity
    }

    /// Add the position at sensor time `t_s`. A sample not after the last
    /// (duplicate or reordered datagram) or non-finite is ignored.
    pub fn update(&mut self, t_s: f64, position: Vector3<f64>) -> Option<Vector3<f64>> {
        if !t_s.is_finite() || !position.iter().all(|v| v.is_finite()) {
            return self.velocity;
        }
        match self.last {
            Some((t0, _)) if t_s <= t0 => return self.velocity,
            Some((t0, p0)) if t_s - t0 <= self.max_gap_s => {
                let dt = t_s - t0;
                let raw = (position - p0) / dt;
                self.velocity = Some(match self.velocity {
                    None => raw,
                    Some(v) => v + (raw - v) * (dt / (self.tau_s + dt)),
                });
            }
            _ => self.velocity = None,
        }
        self.last = Some((t_s, position));
        self.velocity
    }
}

/// The carrier's state (T in the world, and T's origin velocity) from its
/// observation; `t_s` is its sensor time in seconds for the velocity filter.
pub fn carrier_state(
    source: Source,
    sensor_time: Option<SensorTime>,
    receive_ns: u64,
    t_s: f64,
    carrier: &BodyObservation,
    carrier_from_target: &Isometry3<f64>,
    filter: &mut CarrierVelocityFilter,
) -> CarrierState {
    let pose_world = carrier.pose * carrier_from_target;
    let velocity_world = filter.update(t_s, pose_world.translation.vector);
    CarrierState {
        source,
        sensor_time,
        receive_ns,
        pose_world,
        velocity_world,
        quality: Quality::Mocap {
            residual_m: carrier.residual_m,
            occluded: carrier.occluded,
        },
    }
}

/// A North-clockwise bearing of T's X axis (radians) as the East-CCW heading
/// this module uses: `h = pi/2 - bearing`.
pub fn heading_from_bearing(bearing_rad: f64) -> f64 {
    std::f64::consts::FRAC_PI_2 - bearing_rad
}

/// A surveyed, level target for GPS: ENU about light B and T's heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSite {
    enu: EnuFrame,
    r_enu_t: Matrix3<f64>,
}

impl GpsSite {
    /// The site with T's origin at `origin` (ellipsoidal height) and X axis at
    /// `heading_rad` from East, counter-clockwise.
    pub fn new(origin: Geodetic, heading_rad: f64) -> Self {
        Self {
            enu: EnuFrame::new(origin),
            r_enu_t: *Rotation3::from_axis_angle(&Vector3::z_axis(), heading_rad).matrix(),
        }
    }

    /// The ENU frame of the site.
    pub fn enu(&self) -> &EnuFrame {
        &self.enu
    }

    /// An ENU vector in T.
    pub fn enu_to_target(&self, enu: &Vector3<f64>) -> Vector3<f64> {
        self.r_enu_t.transpose() * enu
    }

    /// A geodetic point in T.
    pub fn geodetic_to_target(&self, g: &Geodetic) -> Vector3<f64> {
        self.enu_to_target(&self.enu.to_enu(g))
    }
}

/// The GPS installation: site and where the antenna and camera sit on the
/// vehicle body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsRig {
    /// The target's survey.
    pub site: GpsSite,
    /// The antenna phase centre in the vehicle body frame, metres.
    pub body_antenna_m: Vector3<f64>,
    /// `body_from_camera` (R_BC, t_BC).
    pub body_from_camera: Isometry3<f64>,
}

impl GpsRig {
    /// The camera in T from a fix. With the vehicle's attitude in T (R_TB,
    /// e.g. from its autopilot and the target heading) the antenna-to-camera
    /// lever arm is applied and R_TC given; without it the antenna position is
    /// reported as the camera's, position only. Sigmas (GST, ENU) are turned
    /// into T.
    pub fn reference(
        &self,
        fix: &GpsFix,
        attitude_tb: Option<UnitQuaternion<f64>>,
        receive_ns: u64,
    ) -> Result<Reference, FrameError> {
        if !fix.fix.has_3d_position() {
            return Err(FrameError::NoFix);
        }
        let g = fix.geodetic().ok_or(FrameError::NoFix)?;
        let antenna_t = self.site.geodetic_to_target(&g);
        let (position_t, attitude_tc) = match attitude_tb {
            Some(r_tb) if r_tb.coords.iter().all(|v| v.is_finite()) => {
                let lever_b = self.body_from_camera.translation.vector - self.body_antenna_m;
                (
                    antenna_t + r_tb * lever_b,
                    Some(canonical_quaternion(r_tb * self.body_from_camera.rotation)),
                )
            }
            Some(_) => return Err(FrameError::NonFinite),
            None => (antenna_t, None),
        };
        if !position_t.iter().all(|v| v.is_finite()) {
            return Err(FrameError::NonFinite);
        }
        let sigma_position_m = fix.sigma.and_then(|s| {
            let up = s.alt_m?;
            let cov_enu = Matrix3::from_diagonal(&Vector3::new(
                s.lon_m * s.lon_m,
                s.lat_m * s.lat_m,
                up * up,
            ));
            let cov_t = self.site.r_enu_t.transpose() * cov_enu * self.site.r_enu_t;
            let sd = cov_t.diagonal().map(f64::sqrt);
            sd.iter().all(|v| v.is_finite()).then_some(sd)
        });
        Ok(Reference {
            source: Source::Gps,
            sensor_time: fix.time.map(SensorTime::GpsUtc),
            receive_ns,
            position_t,
            attitude_tc,
            velocity_t: None,
            sigma_position_m,
            quality: Quality::Gps {
                fix: fix.fix,
                hdop: fix.hdop,
            },
        })
    }
}
