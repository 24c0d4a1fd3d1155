//! The Vicon Tracker UDP object stream: decoder and encoder.
//!
//! Layout (little-endian), per datagram: `u32` frame number, `u8` item count;
//! then per item `u8` item id, `u16` item data size, and the data. Item id 0 is
//! an object: `char[24]` name (NUL-padded), 3 x `f64` translation in mm, 3 x
//! `f64` rotation in radians (72 bytes). Datagrams may carry trailing padding.
//!
//! **Rotation convention.** The three angles `(a, b, c)` are Vicon's "Euler
//! XYZ" as the DataStream SDK defines it: the rotation from the object's frame
//! into the world is `R = Rx(a) * Ry(b) * Rz(c)` (rotate about X, then about the
//! new Y, then about the new Z; the SDK extracts `b = asin(R[0][2])`). This is
//! not nalgebra's `from_euler_angles` (which is `Rz * Ry * Rx`).
//!
//! **Occlusion.** The object stream has no flag; Tracker sends an occluded
//! object with all-zero translation and rotation, which [`ViconObject::is_occluded`]
//! reports.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::guard::DropReason;

/// Vicon Tracker's default object-stream port.
pub const DEFAULT_PORT: u16 = 51001;
/// The datagram header: frame number and item count.
pub const HEADER_LEN: usize = 5;
/// An item's header: id and data size.
pub const ITEM_HEADER_LEN: usize = 3;
/// The item id of an object.
pub const OBJECT_ITEM_ID: u8 = 0;
/// The data size of an object item.
pub const OBJECT_DATA_LEN: u16 = 72;
/// The name field of an object.
pub const NAME_LEN: usize = 24;
/// The largest datagram accepted: a full block of 255 objects plus 1 KiB of
/// padding. Anything longer is not this protocol.
pub const MAX_DATAGRAM_LEN: usize =
    HEADER_LEN + 255 * (ITEM_HEADER_LEN + OBJECT_DATA_LEN as usize) + 1024;

/// Why a datagram was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ViconError {
    /// The bytes end inside a header or an item.
    #[error("truncated datagram: {len} bytes")]
    Truncated {
        /// Datagram length.
        len: usize,
    },
    /// Longer than [`MAX_DATAGRAM_LEN`].
    #[error("oversized datagram: {len} bytes")]
    Oversized {
        /// Datagram length.
        len: usize,
    },
    /// An object item whose declared size is not 72.
    #[error("object item of size {size}, expected 72")]
    WrongItemSize {
        /// The declared size.
        size: u16,
    },
    /// More items declared than the bytes could hold even as bare headers,
    /// or more than 255 objects given to the encoder.
    #[error("absurd item count {count}")]
    AbsurdCount {
        /// The count.
        count: usize,
    },
    /// A name that is not UTF-8 or longer than 24 bytes.
    #[error("object name is not UTF-8 of at most 24 bytes")]
    BadName,
}

impl ViconError {
    /// The drop counter this error goes to.
    pub const fn reason(self) -> DropReason {
        match self {
            ViconError::Truncated { .. } => DropReason::Truncated,
            ViconError::Oversized { .. } => DropReason::Oversized,
            ViconError::WrongItemSize { .. } => DropReason::WrongItemSize,
            ViconError::AbsurdCount { .. } => DropReason::AbsurdCount,
            ViconError::BadName => DropReason::Malformed,
        }
    }
}

/// A Vicon object name: at most 24 bytes of UTF-8, stored inline so decoding
/// allocates nothing per object.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct ObjectName {
    bytes: [u8; NAME_LEN],
    len: u8,
}

impl ObjectName {
    /// A name from text; refused if longer than 24 bytes or containing NUL.
    pub fn new(name: &str) -> Result<Self, ViconError> {
        if name.len() > NAME_LEN || name.as_bytes().contains(&0) {
            return Err(ViconError::BadName);
        }
        let mut bytes = [0u8; NAME_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Ok(Self {
            bytes,
            len: name.len() as u8,
        })
    }

    /// The name field as on the wire: up to the first NUL.
    fn from_field(field: &[u8; NAME_LEN]) -> Result<Self, ViconError> {
        let len = field.iter().position(|&b| b == 0).unwrap_or(NAME_LEN);
        std::str::from_utf8(&field[..len]).map_err(|_| ViconError::BadName)?;
        let mut bytes = [0u8; NAME_LEN];
        bytes[..len].copy_from_slice(&field[..len]);
        Ok(Self {
            bytes,
            len: len as u8,
        })
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        // Only valid UTF-8 is ever stored (checked in both constructors).
        std::str::from_utf8(&self.bytes[..self.len as usize]).unwrap_or("")
    }
}

impl std::fmt::Debug for ObjectName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// One tracked object as the stream carries it (raw units: mm, radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViconObject {
    /// The object's name in Tracker.
    pub name: ObjectName,
    /// Translation in the Vicon world, millimetres.
    pub translation_mm: [f64; 3],
    /// Euler XYZ angles `(a, b, c)`, radians: `R = Rx(a) Ry(b) Rz(c)`.
    pub euler_xyz_rad: [f64; 3],
}

impl ViconObject {
    /// An object from a pose in SI units (position in metres, rotation object
    /// to world).
    pub fn from_pose(
        name: ObjectName,
        position_m: Vector3<f64>,
        rotation: &Rotation3<f64>,
    ) -> Self {
        let p = position_m * 1000.0;
        Self {
            name,
            translation_mm: [p.x, p.y, p.z],
            euler_xyz_rad: euler_xyz_from_rotation(rotation),
        }
    }

    /// Position in the Vicon world, metres.
    pub fn position_m(&self) -> Vector3<f64> {
        Vector3::from(self.translation_mm) * 1e-3
    }

    /// Rotation object to world.
    pub fn rotation(&self) -> Rotation3<f64> {
        let [a, b, c] = self.euler_xyz_rad;
        rotation_from_euler_xyz(a, b, c)
    }

    /// The rotation as a unit quaternion.
    /// Composed directly as `qx(a) qy(b) qz(c)` (cheaper than through the
    /// matrix).
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        let [a, b, c] = self.euler_xyz_rad;
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c)
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.translation_mm
            .iter()
            .chain(&self.euler_xyz_rad)
            .all(|v| v.is_finite())
    }

    /// Tracker's occlusion marker: all six numbers exactly zero.
    pub fn is_occluded(&self) -> bool {
        self.translation_mm
            .iter()
            .chain(&self.euler_xyz_rad)
            .all(|&v| v == 0.0)
    }
}

/// `Rx(a) * Ry(b) * Rz(c)`.
pub fn rotation_from_euler_xyz(a: f64, b: f64, c: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::x_axis(), a)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), b)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), c)
}

/// The inverse of [`rotation_from_euler_xyz`], with `b` in [-pi/2, pi/2] and
/// `a`, `c` in (-pi, pi]. At gimbal lock (|b| = pi/2) `c` is set to 0.
pub fn euler_xyz_from_rotation(r: &Rotation3<f64>) -> [f64; 3] {
    let m: &Matrix3<f64> = r.matrix();
    // R = Rx Ry Rz: R02 = sin b; R12 = -sin a cos b; R22 = cos a cos b;
    // R01 = -cos b sin c; R00 = cos b cos c.
    let sb = m[(0, 2)].clamp(-1.0, 1.0);
    let cb = m[(0, 0)].hypot(m[(0, 1)]);
    let b = sb.atan2(cb);
    if cb > 1e-12 {
        let a = (-m[(1, 2)]).atan2(m[(2, 2)]);
        let c = (-m[(0, 1)]).atan2(m[(0, 0)]);
        [a, b, c]
    } else {
        // Gimbal lock: only a + c (b = +pi/2) or a - c (b = -pi/2) is defined.
        // With c = 0, R10 = sin a, R11 = cos a.
        [m[(1, 0)].atan2(m[(1, 1)]), b, 0.0]
    }
}

/// One decoded datagram.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViconFrame {
    /// Tracker's frame number.
    pub frame_number: u32,
    /// The finite objects, in wire order.
    pub objects: Vec<ViconObject>,
    /// Object items dropped for a NaN or infinite number (count them as
    /// [`DropReason::NonFinite`]); the other objects of the datagram stand.
    pub non_finite: u32,
    /// Items with an id other than 0, skipped by their declared size (for
    /// protocol extensions).
    pub unknown_items: u32,
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    f64::from_le_bytes(a)
}

/// Decode one datagram.
pub fn decode(bytes: &[u8]) -> Result<ViconFrame, ViconError> {
    let mut frame = ViconFrame::default();
    decode_into(bytes, &mut frame)?;
    Ok(frame)
}

/// Decode one datagram into `frame`, reusing its storage (no allocation once
/// its vector has grown). On error `frame` holds no objects.
pub fn decode_into(bytes: &[u8], frame: &mut ViconFrame) -> Result<(), ViconError> {
    frame.objects.clear();
    frame.non_finite = 0;
    frame.unknown_items = 0;
    let r = decode_inner(bytes, frame);
    if r.is_err() {
        frame.objects.clear();
    }
    r
}

fn decode_inner(bytes: &[u8], frame: &mut ViconFrame) -> Result<(), ViconError> {
    let len = bytes.len();
    if len > MAX_DATAGRAM_LEN {
        return Err(ViconError::Oversized { len });
    }
    if len < HEADER_LEN {
        return Err(ViconError::Truncated { len });
    }
    frame.frame_number = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
    let count = bytes[4] as usize;
    if count * ITEM_HEADER_LEN > len - HEADER_LEN {
        return Err(ViconError::AbsurdCount { count });
    }
    let mut at = HEADER_LEN;
    for _ in 0..count {
        let Some(head) = bytes.get(at..at + ITEM_HEADER_LEN) else {
            return Err(ViconError::Truncated { len });
        };
        let id = head[0];
        let size = u16::from_le_bytes([head[1], head[2]]);
        at += ITEM_HEADER_LEN;
        let Some(data) = bytes.get(at..at + size as usize) else {
            return Err(ViconError::Truncated { len });
        };
        at += size as usize;
        if id != OBJECT_ITEM_ID {
            frame.unknown_items += 1;
            continue;
        }
        if size != OBJECT_DATA_LEN {
            return Err(ViconError::WrongItemSize { size });
        }
        let mut field = [0u8; NAME_LEN];
        field.copy_from_slice(&data[..NAME_LEN]);
        let name = ObjectName::from_field(&field)?;
        let v = |i: usize| f64_at(data, NAME_LEN + 8 * i);
        let obj = ViconObject {
            name,
            translation_mm: [v(0), v(1), v(2)],
            euler_xyz_rad: [v(3), v(4), v(5)],
        };
        if obj.is_finite() {
            frame.objects.push(obj);
        } else {
            frame.non_finite += 1;
        }
    }
    Ok(())
}

/// Encode a datagram (the simulated vehicle's side), appending to `out`, with
/// `padding` zero bytes after the items. Non-finite values are encoded as
/// given (tests need them).
pub fn encode(
    frame_number: u32,
    objects: &[ViconObject],
    padding: usize,
    out: &mut Vec<u8>,
) -> Result<(), ViconError> {
    let count = u8::try_from(objects.len()).map_err(|_| ViconError::AbsurdCount {
        count: objects.len(),
    })?;
    let len = HEADER_LEN + objects.len() * (ITEM_HEADER_LEN + OBJECT_DATA_LEN as usize) + padding;
    if len > MAX_DATAGRAM_LEN {
        return Err(ViconError::Oversized { len });
    }
    out.reserve(len);
    out.extend_from_slice(&frame_number.to_le_bytes());
    out.push(count);
    for o in objects {
        out.push(OBJECT_ITEM_ID);
        out.extend_from_slice(&OBJECT_DATA_LEN.to_le_bytes());
        out.extend_from_slice(&o.name.bytes);
        for v in o.translation_mm.iter().chain(&o.euler_xyz_rad) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out.resize(out.len() + padding, 0);
    Ok(())
}
