//! OptiTrack NatNet 3.x / 4.x rigid bodies, through the sans-io `natnet` crate.
//!
//! [`NatNetAdapter`] keeps the model definitions (MODELDEF) it has seen, so each
//! rigid body of a frame comes with its Motive name, and converts the pose from
//! Motive's world into the bridge's mocap world, which is z up: Motive streams
//! y up by default, and the adapter applies the +90 degree turn about X
//! (`x' = x, y' = -z, z' = y`) unless told the stream is already z up. The
//! body's own axes are Motive's definition of the rigid body and are kept.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use natnet::{DataSet, Decoder, Message, Version};
use thiserror::Error;

use crate::guard::DropReason;

/// The largest NatNet datagram: a 4-byte header and a 16-bit payload size.
pub const MAX_DATAGRAM_LEN: usize = 4 + u16::MAX as usize;

/// Motive's "up axis" streaming setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpAxis {
    /// Motive's default: y up (converted to z up).
    #[default]
    Y,
    /// Already z up (passed through).
    Z,
}

/// Why a datagram was refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum NatNetError {
    /// Longer than [`MAX_DATAGRAM_LEN`].
    #[error("oversized datagram: {0} bytes")]
    Oversized(usize),
    /// The bytes ended inside a field.
    #[error("truncated datagram")]
    Truncated,
    /// A count that cannot fit the bytes, or a negative count.
    #[error("absurd count")]
    AbsurdCount,
    /// A declared section size that differs from its content.
    #[error("section size mismatch")]
    WrongItemSize,
    /// Any other decoding failure (the crate's message).
    #[error("malformed NatNet datagram: {0}")]
    Malformed(String),
}

impl NatNetError {
    /// The drop counter this error goes to.
    pub fn reason(&self) -> DropReason {
        match self {
            NatNetError::Oversized(_) => DropReason::Oversized,
            NatNetError::Truncated => DropReason::Truncated,
            NatNetError::AbsurdCount => DropReason::AbsurdCount,
            NatNetError::WrongItemSize => DropReason::WrongItemSize,
            NatNetError::Malformed(_) => DropReason::Malformed,
        }
    }
}

impl From<natnet::Error> for NatNetError {
    fn from(e: natnet::Error) -> Self {
        match e {
            natnet::Error::UnexpectedEof { .. } | natnet::Error::UnterminatedString { .. } => {
                NatNetError::Truncated
            }
            natnet::Error::InvalidCount { .. } | natnet::Error::ImplausibleCount { .. } => {
                NatNetError::AbsurdCount
            }
            natnet::Error::SectionSizeMismatch { .. } => NatNetError::WrongItemSize,
            other => NatNetError::Malformed(other.to_string()),
        }
    }
}

/// One rigid body of a frame, in the mocap world (z up, metres).
#[derive(Debug, Clone, PartialEq)]
pub struct MocapBody {
    /// Motive's streaming id.
    pub id: i32,
    /// The name from the model definitions, when one has been received.
    pub name: Option<Arc<str>>,
    /// `world_from_body`.
    pub pose: Isometry3<f64>,
    /// Mean marker error, metres: the tracker's residual.
    pub mean_marker_error_m: f64,
    /// Whether Motive tracked the body this frame; false = occluded, and the
    /// pose is then the last one Motive held or zeros.
    pub tracking_valid: bool,
}

/// What one datagram gave.
#[derive(Debug, Clone, PartialEq)]
pub enum NatNetUpdate {
    /// A frame of data.
    Frame(NatNetFrame),
    /// Model definitions: the number of rigid-body names now known.
    Models(usize),
    /// Any other message (server info, echo, ...).
    Other,
}

/// The rigid bodies of one FrameOfData.
#[derive(Debug, Clone, PartialEq)]
pub struct NatNetFrame {
    /// Motive's frame number.
    pub frame_number: i32,
    /// Motive's software timestamp, seconds.
    pub timestamp_s: f64,
    /// The bodies with finite poses, in wire order.
    pub bodies: Vec<MocapBody>,
    /// Bodies dropped for a non-finite or zero-norm pose
    /// ([`DropReason::NonFinite`]).
    pub non_finite: u32,
}

impl NatNetFrame {
    /// The body with streaming id `id`.
    pub fn body(&self, id: i32) -> Option<&MocapBody> {
        self.bodies.iter().find(|b| b.id == id)
    }

    /// The body named `name` (needs the model definitions).
    pub fn body_named(&self, name: &str) -> Option<&MocapBody> {
        self.bodies.iter().find(|b| b.name.as_deref() == Some(name))
    }
}

/// Decodes NatNet datagrams into rigid bodies with names.
#[derive(Debug, Clone)]
pub struct NatNetAdapter {
    decoder: Decoder,
    up: UpAxis,
    names: HashMap<i32, Arc<str>>,
}

impl NatNetAdapter {
    /// An adapter for the protocol `version` the server reported (SERVERINFO).
    pub fn new(version: Version, up: UpAxis) -> Result<Self, NatNetError> {
        Ok(Self {
            decoder: Decoder::new(version)?,
            up,
            names: HashMap::new(),
        })
    }

    /// The rigid-body names known from model definitions.
    pub fn names(&self) -> &HashMap<i32, Arc<str>> {
        &self.names
    }

    /// Decode one datagram (data or command port).
    pub fn ingest(&mut self, datagram: &[u8]) -> Result<NatNetUpdate, NatNetError> {
        if datagram.len() > MAX_DATAGRAM_LEN {
            return Err(NatNetError::Oversized(datagram.len()));
        }
        match self.decoder.parse(datagram)?.into_message() {
            Message::FrameOfData(f) => {
                let mut bodies = Vec::with_capacity(f.rigid_bodies.len());
                let mut non_finite = 0;
                for rb in &f.rigid_bodies {
                    match self.convert(rb) {
                        Some(b) => bodies.push(b),
                        None => non_finite += 1,
                    }
                }
                Ok(NatNetUpdate::Frame(NatNetFrame {
                    frame_number: f.frame_number,
                    timestamp_s: f.timing.timestamp,
                    bodies,
                    non_finite,
                }))
            }
            Message::ModelDef(m) => {
                for d in &m.datasets {
                    if let DataSet::RigidBody(rb) = d {
                        self.names.insert(rb.id, Arc::from(rb.name.as_str()));
                    }
                }
                Ok(NatNetUpdate::Models(self.names.len()))
            }
            _ => Ok(NatNetUpdate::Other),
        }
    }

    fn convert(&self, rb: &natnet::RigidBody) -> Option<MocapBody> {
        let [px, py, pz] = rb.position.map(f64::from);
        let [qx, qy, qz, qw] = rb.orientation.map(f64::from);
        let err = f64::from(rb.mean_marker_error);
        if ![px, py, pz, qx, qy, qz, qw, err]
            .iter()
            .all(|v| v.is_finite())
        {
            return None;
        }
        let q = Quaternion::new(qw, qx, qy, qz);
        if q.norm() < 1e-6 {
            return None;
        }
        let native = Isometry3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::from_quaternion(q),
        );
        let pose = match self.up {
            UpAxis::Z => native,
            UpAxis::Y => y_up_to_z_up() * native,
        };
        Some(MocapBody {
            id: rb.id,
            name: self.names.get(&rb.id).cloned(),
            pose,
            mean_marker_error_m: err,
            tracking_valid: rb.tracking_valid(),
        })
    }
}

/// `z_up_world_from_y_up_world`: +90 degrees about X (y -> z, z -> -y).
pub fn y_up_to_z_up() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    )
}
