//! What the link is given: the estimator's camera pose and the controller's setpoint,
//! checked once at the door so that nothing downstream sees a NaN or a non-rotation.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use thiserror::Error;

/// Positions further than this from the target are not a landing (and would lose
/// precision as `f32` on the wire).
const MAX_POSITION_M: f64 = 1.0e4;

/// Why an estimate or setpoint was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InputError {
    /// A position component is NaN, infinite or beyond 10 km.
    #[error("position must be finite and within 10 km")]
    Position,
    /// The quaternion is not finite or too far from unit norm to be a rotation (0.9..1.1).
    #[error("quaternion norm {0} is not close to 1")]
    Quaternion(f64),
    /// A sigma is negative, NaN or infinite.
    #[error("sigmas must be finite and >= 0")]
    Sigma,
}

/// One pose from the estimator: the camera in the target frame T (CONVENTIONS.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    capture_ns: u64,
    p_tc: Vector3<f64>,
    q_tc: UnitQuaternion<f64>,
    sigma: [f64; 6],
}

impl Estimate {
    /// `capture_ns`: capture time on our monotonic clock; `p_tc`: camera centre in T, m;
    /// `q_tc`: R_TC as (w, x, y, z), renormalised if its norm is within 10 % of 1;
    /// `sigma`: standard deviations of [x, y, z] (m) and [roll, pitch, yaw] (rad, the
    /// CONVENTIONS.md angles).
    pub fn new(
        capture_ns: u64,
        p_tc: [f64; 3],
        q_tc: [f64; 4],
        sigma: [f64; 6],
    ) -> Result<Self, InputError> {
        let p_tc = checked_position(p_tc)?;
        let q = Quaternion::new(q_tc[0], q_tc[1], q_tc[2], q_tc[3]);
        let norm = q.norm();
        if !(norm.is_finite() && (0.9..=1.1).contains(&norm)) {
            return Err(InputError::Quaternion(norm));
        }
        if !sigma.iter().all(|s| s.is_finite() && *s >= 0.0) {
            return Err(InputError::Sigma);
        }
        Ok(Self {
            capture_ns,
            p_tc,
            q_tc: UnitQuaternion::from_quaternion(q),
            sigma,
        })
    }

    /// Capture time, ns, our clock.
    pub fn capture_ns(&self) -> u64 {
        self.capture_ns
    }

    /// Camera centre in T, m.
    pub fn p_tc(&self) -> Vector3<f64> {
        self.p_tc
    }

    /// R_TC as a unit quaternion.
    pub fn q_tc(&self) -> UnitQuaternion<f64> {
        self.q_tc
    }

    /// Sigmas [x, y, z m; roll, pitch, yaw rad] in the estimator's (T, CONVENTIONS) terms.
    pub fn sigma(&self) -> [f64; 6] {
        self.sigma
    }
}

/// A position setpoint for the vehicle body origin, given in the target frame T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    given_ns: u64,
    position_t: Vector3<f64>,
}

impl Setpoint {
    /// `given_ns`: when the controller produced it (our clock); `position_t`: where the
    /// body origin should be, in T, m.
    pub fn new(given_ns: u64, position_t: [f64; 3]) -> Result<Self, InputError> {
        Ok(Self {
            given_ns,
            position_t: checked_position(position_t)?,
        })
    }

    /// When it was given, ns.
    pub fn given_ns(&self) -> u64 {
        self.given_ns
    }

    /// Desired body position in T, m.
    pub fn position_t(&self) -> Vector3<f64> {
        self.position_t
    }
}

fn checked_position(p: [f64; 3]) -> Result<Vector3<f64>, InputError> {
    if p.iter().all(|x| x.is_finite() && x.abs() <= MAX_POSITION_M) {
        Ok(Vector3::from(p))
    } else {
        Err(InputError::Position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_non_finite_and_non_rotations() {
        let q = [0.0, 1.0, 0.0, 0.0];
        let s = [0.01; 6];
        assert!(Estimate::new(0, [0.1, 0.1, 0.5], q, s).is_ok());
        assert_eq!(
            Estimate::new(0, [f64::NAN, 0.1, 0.5], q, s),
            Err(InputError::Position)
        );
        assert_eq!(
            Estimate::new(0, [1e5, 0.1, 0.5], q, s),
            Err(InputError::Position)
        );
        assert!(matches!(
            Estimate::new(0, [0.1, 0.1, 0.5], [0.0; 4], s),
            Err(InputError::Quaternion(_))
        ));
        assert!(matches!(
            Estimate::new(0, [0.1, 0.1, 0.5], [f64::INFINITY, 0.0, 0.0, 0.0], s),
            Err(InputError::Quaternion(_))
        ));
        let mut bad = s;
        bad[4] = -1.0;
        assert_eq!(
            Estimate::new(0, [0.1, 0.1, 0.5], q, bad),
            Err(InputError::Sigma)
        );
        assert!(Setpoint::new(0, [0.0, f64::NEG_INFINITY, 0.0]).is_err());
    }

    #[test]
    fn near_unit_quaternion_is_renormalised() {
        let e = Estimate::new(0, [0.0; 3], [0.0, 1.05, 0.0, 0.0], [0.0; 6]).unwrap();
        assert!((e.q_tc().quaternion().norm() - 1.0).abs() < 1e-12);
    }
}
