//! What the windows' amplitudes say a strip carries besides the moire.
//!
//! The rulings' terms the alias model predicts are fitted and accounted for in
//! [`super::demod`]; this is the check that needs no model: the scatter of the windows'
//! fringe amplitudes along a strip, beyond their noise, widens every window's sigma.

use super::demod::WindowPhase;

/// Widens the phase sigmas of one strip's windows by what their amplitudes say they
/// carry besides the moire.
///
/// Whatever else lands at the moire's frequency in a window (a ruling folded onto it
/// by the sampling, exactly so when the rulings line up with the pixel rows near the
/// fold heights) adds a vector to the fitted `(b, c)`: along the moire's it changes the
/// amplitude, across it the phase, by the same amount on average. The moire's own
/// amplitude is smooth along a strip (a few per cent of vignetting), so the windows'
/// amplitude scatter about a straight line, beyond what their noise gives (the noise
/// moves the amplitude by `sigma` relative, as it moves the phase), is the size of that
/// extra vector: every window's phase sigma takes it in quadrature. Clean frames come
/// out unchanged; a contaminated strip is down-weighted instead of biasing the pose.
pub fn widen_for_contamination(windows: &mut [WindowPhase]) {
    let n = windows.len();
    if n < 4 {
        return;
    }
    let nf = n as f64;
    let (sx, sa) = windows
        .iter()
        .fold((0.0, 0.0), |(x, a), w| (x + w.along, a + w.amplitude));
    let (mx, ma) = (sx / nf, sa / nf);
    let (mut sxx, mut sxa) = (0.0, 0.0);
    for w in windows.iter() {
        sxx += (w.along - mx) * (w.along - mx);
        sxa += (w.along - mx) * (w.amplitude - ma);
    }
    let slope = if sxx > 0.0 { sxa / sxx } else { 0.0 };
    let mut dev2 = 0.0;
    let mut noise2 = 0.0;
    for w in windows.iter() {
        let line = ma + slope * (w.along - mx);
        if !(line > 0.0) {
            return;
        }
        let d = (w.amplitude - line) / line;
        dev2 += d * d;
        noise2 += w.sigma * w.sigma;
    }
    let extra2 = dev2 / (nf - 2.0) - noise2 / nf;
    if extra2 > 0.0 {
        for w in windows.iter_mut() {
            w.sigma = (w.sigma * w.sigma + extra2).sqrt();
            w.noise = (w.noise * w.noise + extra2).sqrt();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::demod::NC;
    use super::*;
    use nalgebra::{Point2, Vector2};

    fn windows(amplitudes: &[f64]) -> Vec<WindowPhase> {
        amplitudes
            .iter()
            .enumerate()
            .map(|(k, &a)| WindowPhase {
                strip: 0,
                ray: Vector2::zeros(),
                pixel: Point2::origin(),
                predicted: 0.0,
                residual: 0.0,
                sigma: 0.02,
                amplitude: a,
                count: 100,
                along: 0.01 * k as f64,
                leak: 0.0,
                leak_vec: [0.0; NC],
                noise: 0.02,
            })
            .collect()
    }

    #[test]
    fn clean_strips_keep_their_sigmas_and_contaminated_ones_widen() {
        // A smooth vignetting trend with 1 % scatter (under the 2 % phase noise).
        let mut clean = windows(&[600.0, 606.0, 609.0, 618.0, 621.0, 630.0]);
        widen_for_contamination(&mut clean);
        assert!(clean.iter().all(|w| w.sigma == 0.02));
        // Amplitudes scattered by 30 %: something else sits at the moire frequency.
        let mut dirty = windows(&[650.0, 410.0, 615.0, 400.0, 670.0, 540.0, 610.0]);
        widen_for_contamination(&mut dirty);
        let s = dirty[0].sigma;
        assert!(s > 0.15 && s < 0.4, "{s}");
        assert!(dirty.iter().all(|w| w.sigma == s));
        // Too few windows to tell a trend from contamination: left alone.
        let mut few = windows(&[650.0, 410.0, 615.0]);
        widen_for_contamination(&mut few);
        assert!(few.iter().all(|w| w.sigma == 0.02));
    }
}
