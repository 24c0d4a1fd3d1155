//! The integer ambiguity of section 2.4: how many 2 pi the measured (wrapped) phase of
//! each strip is from its true phase, kept right from frame to frame.
//!
//! - Seeding (section 3.3): on acquisition, the phase a strip *would* show from a known
//!   camera position (the external reference, as the thesis used Vicon; else the lights'
//!   pose) fixes n as the nearest integer.
//! - Unwrapping: afterwards each strip's phase is unwrapped near its prediction, the
//!   previous frame's unwrapped phase moved by what the model says the camera's motion
//!   changed it (the motion from the lights' poses, the height from this frame's dots),
//!   so a fast descent or a drift of more than half a fringe between frames does not
//!   slip.
//! - The coarse-to-fine ladder: lights -> coarse -> fine. A rung's position must agree
//!   with the coarser one within a tolerance (a fraction of the finer period). Off by a
//!   whole number of periods, the finer integer is corrected from the coarser one (the
//!   thesis's recovery); anything in between is ambiguous and the frame is refused as
//!   [`Reason::IntegerConflict`] rather than risk a slip.

use crate::estimate::Reason;
use std::f64::consts::PI;

/// Unwraps `wrapped` to the value nearest `predicted`: (unwrapped, n) with
/// `unwrapped = wrapped + 2 pi n`.
pub fn unwrap_near(wrapped: f64, predicted: f64) -> (f64, i64) {
    let n = ((predicted - wrapped) / (2.0 * PI)).round();
    (wrapped + 2.0 * PI * n, n as i64)
}

/// How a finer rung's position agrees with a coarser one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// Whole finer periods the finer position is off by (0 when consistent).
    pub periods: i64,
    /// What is left, in finer periods, after removing them (|residual| <= 0.5).
    pub residual: f64,
}

/// Compares a finer position with a coarser estimate of the same coordinate. `period`
/// is how far the finer position moves per 2 pi of its phase. `Err(IntegerConflict)`
/// when the residual exceeds `tolerance` periods: the finer integer cannot be told.
pub fn agree(finer: f64, coarser: f64, period: f64, tolerance: f64) -> Result<Agreement, Reason> {
    if !(period > 0.0 && finer.is_finite() && coarser.is_finite()) {
        return Err(Reason::IntegerConflict);
    }
    let off = (finer - coarser) / period;
    let periods = off.round();
    let residual = off - periods;
    if residual.abs() > tolerance {
        return Err(Reason::IntegerConflict);
    }
    Ok(Agreement {
        periods: periods as i64,
        residual,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwraps_to_the_nearest_turn() {
        let (u, n) = unwrap_near(0.1, 4.0 * PI + 0.5);
        assert_eq!(n, 2);
        assert!((u - (0.1 + 4.0 * PI)).abs() < 1e-12);
        let (u, n) = unwrap_near(3.0, -3.0);
        assert_eq!(n, -1);
        assert!((u - (3.0 - 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn ladder_corrects_whole_periods_and_refuses_halves() {
        // Fine 17 mm period, off by one period plus 1 mm: corrected by one.
        let a = agree(0.110 + 0.017, 0.111, 0.017, 0.3).unwrap();
        assert_eq!(a.periods, 1);
        assert!((a.residual - (-0.001 / 0.017)).abs() < 1e-9);
        // Consistent.
        assert_eq!(agree(0.110, 0.112, 0.017, 0.3).unwrap().periods, 0);
        // Half a period apart: ambiguous.
        assert_eq!(
            agree(0.110, 0.110 + 0.0085, 0.017, 0.3),
            Err(Reason::IntegerConflict)
        );
        assert_eq!(
            agree(f64::NAN, 0.0, 0.017, 0.3),
            Err(Reason::IntegerConflict)
        );
    }
}
