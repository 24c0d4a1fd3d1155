//! The single-bin DFT of the thesis, made leakage-free: a least-squares fit of
//! `I = a + b cos(theta) + c sin(theta)` at the known moire phase progression `theta`.
//!
//! Why not the raw single-bin DFT `sum I e^{-i theta}`: a strip holds only ~1 to 12
//! moire periods (the coarse ones 1 to 3), never a whole number, so the mean
//! brightness leaks into the bin and biases the phase by up to tens of degrees. Fitting
//! the mean (and, optionally, a linear brightness trend from vignetting or uneven
//! backlighting) together with the cosine and sine removes that leakage exactly, and
//! the fit's covariance says how well the phase is known even for less than a period.
//! For a whole number of uniformly sampled periods the fit reduces to the DFT bin.

use nalgebra::{SMatrix, SVector};

/// The fitted fringe: `I(theta) ~ mean + amplitude cos(theta + phase)` (+ trend).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseFit {
    /// The moire phase where `theta = 0`, radians in (-pi, pi]. Brightest where
    /// `theta + phase = 0 (mod 2 pi)`.
    pub phase: f64,
    /// Amplitude of the fundamental (brightness units of the input).
    pub amplitude: f64,
    /// Mean brightness (at the centre of the trend).
    pub mean: f64,
    /// RMS of what the model leaves unexplained: noise, harmonics, the printed carrier.
    pub residual_rms: f64,
    /// One-sigma uncertainty of `phase` (radians), from the fit covariance scaled by the
    /// residual, assuming independent samples.
    pub phase_sigma: f64,
    /// Number of samples fitted.
    pub samples: usize,
}

impl PhaseFit {
    /// Fringe contrast: amplitude over mean brightness (0 when the mean is not positive).
    pub fn contrast(&self) -> f64 {
        if self.mean > 0.0 {
            self.amplitude / self.mean
        } else {
            0.0
        }
    }

    /// Amplitude over the residual RMS: how far the fringe stands out of the rest.
    pub fn snr(&self) -> f64 {
        if self.residual_rms > 0.0 {
            self.amplitude / self.residual_rms
        } else {
            f64::INFINITY
        }
    }
}

/// Fits `values[i] ~ a + b cos(theta[i]) + c sin(theta[i]) (+ e t[i])` by least squares,
/// `t` running from -1 to 1 over the samples (only with `trend`). `None` with fewer than
/// 8 samples, mismatched lengths, non-finite input or a singular system (theta spanning
/// too little of a period to separate the mean from the fringe).
pub fn fit_phase(theta: &[f64], values: &[f64], trend: bool) -> Option<PhaseFit> {
    let n = theta.len();
    if n < 8 || values.len() != n {
        return None;
    }
    if trend {
        fit::<4>(theta, values)
    } else {
        fit::<3>(theta, values)
    }
}

/// The regressors of sample `i` of `n`: 1, cos, sin (, t).
fn regressors<const P: usize>(theta: f64, i: usize, n: usize) -> SVector<f64, P> {
    let (s, c) = theta.sin_cos();
    let mut x = SVector::<f64, P>::zeros();
    x[0] = 1.0;
    x[1] = c;
    x[2] = s;
    if P > 3 {
        x[3] = if n > 1 {
            2.0 * i as f64 / (n - 1) as f64 - 1.0
        } else {
            0.0
        };
    }
    x
}

fn fit<const P: usize>(theta: &[f64], values: &[f64]) -> Option<PhaseFit> {
    let n = theta.len();
    let mut ata = SMatrix::<f64, P, P>::zeros();
    let mut atb = SVector::<f64, P>::zeros();
    let mut btb = 0.0;
    for (i, (&t, &v)) in theta.iter().zip(values).enumerate() {
        if !t.is_finite() || !v.is_finite() {
            return None;
        }
        let x = regressors::<P>(t, i, n);
        ata += x * x.transpose();
        atb += x * v;
        btb += v * v;
    }
    // Conditioning guard: a fit over a sliver of a period cannot tell the fringe from the
    // mean; Cholesky succeeds on such near-singular systems, so check the pivots' spread.
    let chol = ata.cholesky()?;
    let l = chol.l();
    let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
    for k in 0..P {
        dmin = dmin.min(l[(k, k)]);
        dmax = dmax.max(l[(k, k)]);
    }
    if dmin.is_nan() || dmin <= 1e-6 * dmax {
        return None;
    }
    let p = chol.solve(&atb);
    let inv = chol.inverse();
    // Residual sum of squares from the normal equations: |b|^2 - p^T A^T b.
    let rss = (btb - p.dot(&atb)).max(0.0);
    let dof = (n - P).max(1) as f64;
    let s2 = rss / dof;
    let (b, c) = (p[1], p[2]);
    let amp2 = b * b + c * c;
    let amplitude = amp2.sqrt();
    // I = a + A cos(theta + phi) = a + A cos(phi) cos(theta) - A sin(phi) sin(theta).
    let phase = (-c).atan2(b);
    // Linearised: d phi = (b dc - c db) / A^2 with a sign flip that does not change
    // the variance.
    let var = if amp2 > 0.0 {
        s2 * (c * c * inv[(1, 1)] + b * b * inv[(2, 2)] - 2.0 * b * c * inv[(1, 2)]) / (amp2 * amp2)
    } else {
        f64::INFINITY
    };
    Some(PhaseFit {
        phase,
        amplitude,
        mean: p[0],
        residual_rms: s2.sqrt(),
        phase_sigma: var.max(0.0).sqrt(),
        samples: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A raised triangle wave of the moire phase (what two Ronchi rulings give),
    /// brightest at phase 0.
    fn triangle(phi: f64) -> f64 {
        let x = phi.rem_euclid(2.0 * PI) / PI; // 0..2
        if x <= 1.0 {
            1.0 - x
        } else {
            x - 1.0
        }
    }

    fn wrap(a: f64) -> f64 {
        (a + PI).rem_euclid(2.0 * PI) - PI
    }

    #[test]
    fn recovers_known_phase_of_a_cosine_over_a_fraction_of_periods() {
        for &(periods, phi) in &[(1.3, 0.7), (2.6, -2.9), (0.8, 3.0), (7.25, -0.2)] {
            let n = 200;
            let theta: Vec<f64> = (0..n)
                .map(|i| 2.0 * PI * periods * i as f64 / n as f64)
                .collect();
            let values: Vec<f64> = theta
                .iter()
                .map(|t| 100.0 + 30.0 * (t + phi).cos())
                .collect();
            let f = fit_phase(&theta, &values, false).unwrap();
            assert!(
                wrap(f.phase - phi).abs() < 1e-9,
                "{periods}: {} vs {phi}",
                f.phase
            );
            assert!((f.amplitude - 30.0).abs() < 1e-9 && (f.mean - 100.0).abs() < 1e-9);
        }
    }

    #[test]
    fn raw_dft_leaks_where_the_fit_does_not() {
        // 1.5 periods on a bright mean: the raw single bin is biased, the fit is not.
        let n = 150;
        let phi = 1.0;
        let theta: Vec<f64> = (0..n).map(|i| 3.0 * PI * i as f64 / n as f64).collect();
        let values: Vec<f64> = theta
            .iter()
            .map(|t| 200.0 + 20.0 * (t + phi).cos())
            .collect();
        let (re, im) = theta
            .iter()
            .zip(&values)
            .fold((0.0, 0.0), |(re, im), (t, v)| {
                (re + v * t.cos(), im - v * t.sin())
            });
        let raw = im.atan2(re);
        assert!(
            wrap(raw - phi).abs() > 0.3,
            "raw bin should leak here: {raw}"
        );
        let f = fit_phase(&theta, &values, false).unwrap();
        assert!(wrap(f.phase - phi).abs() < 1e-9);
    }

    #[test]
    fn triangle_wave_phase_and_trend_with_noise() {
        // Deterministic pseudo-noise; triangle fringes on a sloping background.
        let n = 300;
        let phi = -1.9;
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 2.0
        };
        let theta: Vec<f64> = (0..n)
            .map(|i| 2.0 * PI * 2.2 * i as f64 / n as f64)
            .collect();
        let values: Vec<f64> = theta
            .iter()
            .enumerate()
            .map(|(i, t)| 150.0 + 0.1 * i as f64 + 60.0 * triangle(t + phi) + 3.0 * noise())
            .collect();
        let f = fit_phase(&theta, &values, true).unwrap();
        // Odd harmonics of the triangle are orthogonal enough over 2.2 periods.
        assert!(wrap(f.phase - phi).abs() < 0.05, "{} vs {phi}", f.phase);
        assert!(f.phase_sigma > 0.0 && f.phase_sigma < 0.05);
        // Without the trend term the slope biases the phase more.
        let g = fit_phase(&theta, &values, false).unwrap();
        assert!(wrap(g.phase - phi).abs() > wrap(f.phase - phi).abs());
    }

    #[test]
    fn refuses_degenerate_input() {
        assert!(fit_phase(&[0.0; 4], &[1.0; 4], false).is_none());
        let theta = vec![0.5; 50];
        assert!(fit_phase(&theta, &vec![1.0; 50], false).is_none());
        let theta: Vec<f64> = (0..50).map(|i| i as f64 * 0.3).collect();
        let mut values = vec![1.0; 50];
        values[3] = f64::NAN;
        assert!(fit_phase(&theta, &values, false).is_none());
        assert!(fit_phase(&theta, &values[..40], false).is_none());
    }

    #[test]
    fn flat_signal_has_no_amplitude() {
        let theta: Vec<f64> = (0..100).map(|i| i as f64 * 0.2).collect();
        let f = fit_phase(&theta, &vec![80.0; 100], false).unwrap();
        assert!(f.amplitude < 1e-9 && f.contrast() < 1e-9);
    }
}
