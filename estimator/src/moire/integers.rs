//! The fringe integers, without any reference: the coarse-to-fine ladder and its checks.
//!
//! A window's phase is only known modulo 2 pi. The ladder makes every wrap count
//! explicit before any pose is given:
//! 1. the coarse strips are demodulated against the phase the lights' pose predicts.
//!    Their wrap is 10 degrees of ray angle (2 pi / (2 pi d / (k L_coarse))), far above
//!    what a five-light fit errs by, so "within pi of the lights" is the coarse integer;
//!    the windows of one strip must agree with each other;
//! 2. the lights plus coarse fit predicts the fine phase to a small fraction of its
//!    2.3-degree wrap: each fine strip's windows must sit close to that prediction
//!    (fine against coarse), X and Y each on their own;
//! 3. after the joint fit every block of residuals (lights, each strip) must be
//!    consistent with its noise: a slipped integer shows as a strip off by a large
//!    fraction of 2 pi (coarse) or as lights off by pixels (a fine slip tilts the
//!    attitude by 2.3 degrees, which the lights see).
//!
//! Whatever disagrees is [`Reason::IntegerConflict`]; there is no silent 2 pi slip.

use super::demod::WindowPhase;
use super::fit::wrap;
use crate::estimate::Reason;

/// Largest residual drift between neighbouring windows a smooth trend may have, rad.
pub const MAX_DRIFT_PER_WINDOW: f64 = 0.5;

/// Circular mean and spread (1 - resultant length) of a strip's window residuals.
pub fn circular_stats(windows: &[WindowPhase], strip: usize) -> Option<(f64, f64, usize)> {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0usize);
    for w in windows.iter().filter(|w| w.strip == strip) {
        s += w.residual.sin();
        c += w.residual.cos();
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let r = (s * s + c * c).sqrt() / n as f64;
    Some((s.atan2(c), 1.0 - r, n))
}

/// Checks one strip's windows against the prediction they were demodulated with, and
/// unwraps them along the strip. A slightly wrong lens leaves a smooth trend of the
/// residual along the strip (a fraction of a radian), never a jump: the residuals are
/// unwrapped window to window, a straight line is fitted along the strip, and its value
/// at the strip's centre is the strip's offset from the prediction, which must stay
/// within `limit` rad (otherwise the integer is in doubt). Windows straying more than
/// `outlier` rad from the line are dropped (a local blemish), but if more than a third
/// of them stray the strip is a conflict.
pub fn check_strip(
    windows: &mut Vec<WindowPhase>,
    strip: usize,
    limit: f64,
    outlier: f64,
) -> Result<(), Reason> {
    let mut idx: Vec<usize> = (0..windows.len())
        .filter(|&i| windows[i].strip == strip)
        .collect();
    if idx.is_empty() {
        return Err(Reason::WeakFringes);
    }
    idx.sort_by(|&a, &b| windows[a].along.total_cmp(&windows[b].along));
    // Unwrap from the window nearest the strip's middle outwards.
    let mid = idx.len() / 2;
    let mut unwrapped = vec![0.0; idx.len()];
    unwrapped[mid] = windows[idx[mid]].residual;
    for k in mid + 1..idx.len() {
        unwrapped[k] = unwrapped[k - 1] + wrap(windows[idx[k]].residual - unwrapped[k - 1]);
    }
    for k in (0..mid).rev() {
        unwrapped[k] = unwrapped[k + 1] + wrap(windows[idx[k]].residual - unwrapped[k + 1]);
    }
    let along: Vec<f64> = idx.iter().map(|&i| windows[i].along).collect();
    let (centre, slope) = line_fit(&along, &unwrapped);
    let mean_along = along.iter().sum::<f64>() / along.len() as f64;
    // The whole strip sits a multiple of 2 pi away from where the unwrapping started.
    let offset = wrap(centre);
    let shift = offset - centre;
    if offset.abs() > limit {
        return Err(Reason::IntegerConflict);
    }
    // A lens error drifts the residual by a small fraction of a radian per window; a
    // steep "trend" is phases scattered round the circle, not a trend.
    let spacing = (along[along.len() - 1] - along[0]) / (along.len().max(2) - 1) as f64;
    if (slope * spacing).abs() > MAX_DRIFT_PER_WINDOW {
        return Err(Reason::IntegerConflict);
    }
    let mut drop = Vec::new();
    for (k, &i) in idx.iter().enumerate() {
        let value = unwrapped[k] + shift;
        let line = offset + slope * (along[k] - mean_along);
        if (value - line).abs() > outlier {
            drop.push(i);
        } else {
            windows[i].residual = value;
        }
    }
    if 3 * drop.len() > idx.len() {
        return Err(Reason::IntegerConflict);
    }
    drop.sort_unstable();
    for i in drop.into_iter().rev() {
        windows.remove(i);
    }
    Ok(())
}

/// Robust line through (x, y) (Theil-Sen: median of pairwise slopes, then the median
/// offset): (value at the mean x, slope). A blemished window cannot drag it.
fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len();
    let mx = x.iter().sum::<f64>() / n as f64;
    // Windows are a moire period apart; fewer than three cannot tell a trend from noise.
    let slope = if n >= 3 {
        let mut slopes = Vec::with_capacity(n * (n - 1) / 2);
        for i in 0..n {
            for j in i + 1..n {
                if (x[j] - x[i]).abs() > 1e-12 {
                    slopes.push((y[j] - y[i]) / (x[j] - x[i]));
                }
            }
        }
        median(&mut slopes).unwrap_or(0.0)
    } else {
        0.0
    };
    let mut offsets: Vec<f64> = x.iter().zip(y).map(|(a, b)| b - slope * (a - mx)).collect();
    (median(&mut offsets).unwrap_or(0.0), slope)
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    })
}

/// The wrap count of a phase (the integer of a strip at a reference ray).
pub fn wrap_count(phase: f64) -> i64 {
    (phase / std::f64::consts::TAU).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point2, Vector2};

    fn w(strip: usize, residual: f64) -> WindowPhase {
        WindowPhase {
            strip,
            ray: Vector2::zeros(),
            pixel: Point2::origin(),
            predicted: 0.0,
            residual,
            sigma: 0.03,
            amplitude: 100.0,
            count: 50,
            along: 0.0,
            leak: 0.0,
            leak_vec: [0.0; crate::moire::demod::NC],
            noise: 0.03,
        }
    }

    #[test]
    fn agreeing_windows_pass_and_blemishes_are_dropped() {
        let mut ws = vec![w(0, 0.1), w(0, 0.12), w(0, 0.08), w(0, 2.5), w(1, -0.2)];
        for (k, x) in ws.iter_mut().enumerate() {
            x.along = k as f64;
        }
        check_strip(&mut ws, 0, 1.0, 1.0).unwrap();
        assert_eq!(ws.len(), 4);
        assert!(ws.iter().all(|x| x.residual < 2.0));
    }

    #[test]
    fn a_smooth_trend_across_the_wrap_is_unwrapped() {
        // A lens a little off: residuals drift from 2.6 to 3.4 rad (wrapped past pi);
        // relative to a prediction whose integer is one off, the strip is at ~ -3.1: refused.
        let mut ws: Vec<WindowPhase> = (0..6)
            .map(|k| {
                let mut x = w(0, wrap(2.6 + 0.16 * k as f64));
                x.along = k as f64;
                x
            })
            .collect();
        assert_eq!(
            check_strip(&mut ws, 0, 1.0, 0.5),
            Err(Reason::IntegerConflict)
        );
        let mut ws: Vec<WindowPhase> = (0..6)
            .map(|k| {
                let mut x = w(0, -0.4 + 0.16 * k as f64);
                x.along = k as f64;
                x
            })
            .collect();
        check_strip(&mut ws, 0, 1.0, 0.5).unwrap();
        assert_eq!(ws.len(), 6);
    }

    #[test]
    fn a_strip_far_from_its_prediction_is_a_conflict() {
        let mut ws = vec![w(0, 2.9), w(0, 3.0), w(0, -3.1)];
        assert_eq!(
            check_strip(&mut ws, 0, 1.0, 1.0),
            Err(Reason::IntegerConflict)
        );
        // Scattered all round the circle: no integer can be trusted.
        let mut ws = vec![
            w(0, 0.0),
            w(0, 3.0),
            w(0, -1.5),
            w(0, 1.5),
            w(0, -2.5),
            w(0, 2.0),
        ];
        for (k, x) in ws.iter_mut().enumerate() {
            x.along = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0][k];
        }
        assert_eq!(
            check_strip(&mut ws, 0, 1.0, 1.0),
            Err(Reason::IntegerConflict)
        );
        let mut ws = vec![w(1, 0.0)];
        assert_eq!(check_strip(&mut ws, 0, 1.0, 1.0), Err(Reason::WeakFringes));
        assert_eq!(wrap_count(6.4), 1);
        assert_eq!(wrap_count(-3.0), 0);
    }
}
