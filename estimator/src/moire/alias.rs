//! Where the rulings' own terms land after the sensor samples them, predicted from the pose.
//!
//! Two 50 % square-wave rulings `T(rho) T(rho + Phi)` put into the image, besides the
//! moire `cos Phi`, every product of their harmonics: `cos((m + n) rho + n Phi)` for
//! `m, n` in {0, +-1, +-3, +-5, ...}, of amplitude `pi^2 |c_m c_n|` relative to the
//! moire (`c_0 = 1/2`, `c_k = 1 / (pi k)` for odd `k`). Their frequencies in the image,
//! `F = (m + n) f_top + n f_moire` (cycles a pixel), are one to several cycles a pixel,
//! far from the moire's ~0.05; but the image is formed by averaging a regular grid of
//! point samples in each pixel ([`SUBSAMPLES`] a side: that average passes again what
//! lies near a multiple of [`SUBSAMPLES`] cycles a pixel), sampled once a pixel (which
//! folds `F` to `F - round(F)`), blurred at pixel rate ([`BLUR_SIGMA_PX`]), and summed
//! over the estimator's blocks (then folded again at the block rate). A term whose
//! folded frequency lands within a window's main lobe around the moire's adds to the
//! window's fitted `(b, c)` and so moves its phase.
//!
//! The pose predicts all of it: the local frequencies from the camera model, each
//! stage's response at them, and, by demodulating the predicted term itself over the
//! window's blocks ([`super::demod`] does that with the phases `(m + n) rho + n Phi` at
//! every block), how much of it the window's fit takes as moire. The term's offset
//! (`rho` to a fraction of a ruling period) is not known, so the leakage is taken at
//! its worst over that offset. This replaces guessing contamination from the windows'
//! amplitudes by predicting it from the physics of the image formation, which the
//! renderer study (capture's `render_agreement` test) pins to 4 x 4 samples and a
//! 0.55 px blur for the independent renderer of the shared samples.

use super::model::StripModel;
use crate::camera::Camera;
use crate::pose::Pose;
use nalgebra::{Point2, Vector2, Vector3};
use std::f64::consts::{PI, TAU};

/// Point samples per pixel side of the image formation assumed.
pub const SUBSAMPLES: usize = 4;
/// Pixel-rate Gaussian blur of the image formation assumed, px.
pub const BLUR_SIGMA_PX: f64 = 0.55;
/// Most terms followed per strip (those most able to pass for moire). Each carries a
/// free amplitude over the strip; their leakage enters the fit as one correlated
/// pattern a strip, so a term the data cannot separate costs one combination of the
/// strip's windows, not their weight. Eight gave the same fixes as six on the render
/// sets (within a frame in a thousand) for 0.1 ms more a frame at 640x480.
pub const MAX_TERMS: usize = 6;
/// Terms passed weaker than this (relative to the moire) are not followed.
const MIN_AMPLITUDE: f64 = 0.004;
/// Highest ruling harmonic considered. High harmonics are weak (1/k) but the 4 x 4
/// point grid passes whole whatever lands near a multiple of 4 cycles a pixel: at
/// 0.65 m heading 117 degrees, the top ruling's 7th and 9th harmonics times the
/// bottom's fundamental (8 f_top + f_moire, 8 f_top = (-4, -8) cycles a pixel) pass
/// at 0.11 to 0.14 of the moire onto its frequency, and moved windows by 0.15 to 0.29
/// rad while 5 was the limit.
pub const MAX_HARMONIC: i32 = 13;

/// One ruling term: phase `top * rho + bottom * Phi`, and how strongly the image
/// formation passes it relative to the moire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    pub top: i32,
    pub bottom: i32,
    pub amplitude: f64,
    /// How much of it a window about one moire period long can take as moire: the
    /// amplitude over `1 + r^2`, `r` the distance of its folded frequency from the
    /// moire's (either sign) in units of the moire frequency (the window's bandwidth).
    pub potential: f64,
}

/// Square-wave Fourier coefficient magnitude of harmonic `k`, times pi.
fn coefficient(k: i32) -> f64 {
    match k {
        0 => PI / 2.0,
        k if k % 2 != 0 => 1.0 / k.abs() as f64,
        _ => 0.0,
    }
}

/// The (top, bottom, relative amplitude) of every term, one of each conjugate pair,
/// the moire and its own harmonics left out (they are low-frequency by nature).
fn all_terms() -> &'static [(i32, i32, f64)] {
    static TERMS: std::sync::OnceLock<Vec<(i32, i32, f64)>> = std::sync::OnceLock::new();
    TERMS.get_or_init(|| {
        let mut out = Vec::new();
        for m in -MAX_HARMONIC..=MAX_HARMONIC {
            for n in 0..=MAX_HARMONIC {
                let amp = coefficient(m) * coefficient(n);
                if amp == 0.0 || (n == 0 && m <= 0) || m + n == 0 {
                    continue;
                }
                out.push((m + n, n, amp));
            }
        }
        out
    })
}

/// The nearest integer (ties to even) of a frequency: adding and removing 1.5 * 2^52
/// rounds in the FPU, where `f64::round` is a library call on the baseline x86-64
/// target and the term search folds hundreds of frequencies a window.
#[inline]
fn nearest(x: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    if x.abs() < 1e15 {
        (x + SHIFT) - SHIFT
    } else {
        x.round()
    }
}

/// Response of an average of `s` point samples spread evenly over one unit, at `f`
/// cycles a unit (signed): the Dirichlet kernel `sin(pi f) / (s sin(pi f / s))`,
/// `(-1)^(k (s - 1))` where `f` is the multiple `k s` (the samples then all agree).
fn grid_response(s: usize, f: f64) -> f64 {
    let sf = s as f64;
    let den = sf * (PI * f / sf).sin();
    if den.abs() > 1e-9 {
        (PI * f).sin() / den
    } else {
        let k = (f / sf).round() as i64;
        if (k * (s as i64 - 1)) % 2 == 0 {
            1.0
        } else {
            -1.0
        }
    }
}

/// Response of the whole image formation and block summing to a sinusoid of `f`
/// cycles a pixel (unfolded), with blocks of `block` pixels.
pub fn response(f: Vector2<f64>, block: usize) -> f64 {
    let mut r = 1.0;
    for x in [f.x, f.y] {
        let folded = x - nearest(x);
        r *= grid_response(SUBSAMPLES, x);
        r *= (-2.0 * (PI * BLUR_SIGMA_PX * folded).powi(2)).exp();
        r *= grid_response(block, folded * block as f64);
    }
    r.abs()
}

/// Local image frequencies (cycles a pixel) of the top ruling and of the moire at the
/// strip point `(along, across)`, from the camera model and the pose.
pub fn local_frequencies(
    camera: &Camera,
    pose: &Pose,
    strip: &StripModel,
    along: f64,
    across: f64,
) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let q = strip.point(along, across);
    let px = camera.project(&pose.target_to_camera(&Vector3::new(q.x, q.y, 0.0)))?;
    let m = pose.rotation.to_rotation_matrix();
    let c = pose.position;
    let at = |du: f64, dv: f64| -> Option<(f64, f64)> {
        let n = camera.pixel_to_normalized(Point2::new(px.x + du, px.y + dv));
        let r = m * Vector3::new(n.x, n.y, 1.0);
        if !(r.z < -1e-9) {
            return None;
        }
        let t = -c.z / r.z;
        let (a, _) = strip.coords(Vector2::new(c.x + t * r.x, c.y + t * r.y));
        Some((a / strip.wavelength, strip.phase(&r)? / TAU))
    };
    let (xp, xm, yp, ym) = (at(0.5, 0.0)?, at(-0.5, 0.0)?, at(0.0, 0.5)?, at(0.0, -0.5)?);
    let top = Vector2::new(xp.0 - xm.0, yp.0 - ym.0);
    let moire = Vector2::new(xp.1 - xm.1, yp.1 - ym.1);
    Some((top, moire))
}

/// Where a sinusoid of `f` cycles a pixel lands once sampled every pixel and then
/// every block of `block` pixels.
pub fn folded(f: Vector2<f64>, block: usize) -> Vector2<f64> {
    folded_at(f, [block, block])
}

/// [`folded`] with the block samples `rate` pixels apart on each image axis (the
/// demodulation may use every other block row of a large strip).
pub fn folded_at(f: Vector2<f64>, rate: [usize; 2]) -> Vector2<f64> {
    let fold = |x: f64, b: f64| {
        let px = x - nearest(x);
        px - nearest(px * b) / b
    };
    Vector2::new(fold(f.x, rate[0] as f64), fold(f.y, rate[1] as f64))
}

/// The terms one window passes, most able to pass for moire first, their strengths
/// relative to the moire's own response.
pub fn window_terms(top: Vector2<f64>, moire: Vector2<f64>, block: usize) -> Vec<Term> {
    window_terms_sampled(top, moire, block, 1)
}

/// [`window_terms`] for a demodulation that uses every `row_step`-th block row.
pub fn window_terms_sampled(
    top: Vector2<f64>,
    moire: Vector2<f64>,
    block: usize,
    row_step: usize,
) -> Vec<Term> {
    let rate = [block, block * row_step.max(1)];
    let own = response(moire, block).max(1e-6);
    let fm = folded_at(moire, rate);
    let inv_scale2 = 1.0 / moire.norm_squared().max(1e-12);
    let mut out: Vec<Term> = all_terms()
        .iter()
        .filter_map(|&(t, b, amp)| {
            let f = top * t as f64 + moire * b as f64;
            let ff = folded_at(f, rate);
            let r2 = (ff - fm).norm_squared().min((ff + fm).norm_squared()) * inv_scale2;
            // The response is at most 1: a term that could not reach MIN_AMPLITUDE
            // of potential even passed whole is not worth its trigonometry.
            if amp < MIN_AMPLITUDE * own * (1.0 + r2) {
                return None;
            }
            let amplitude = amp * response(f, block) / own;
            (amplitude >= MIN_AMPLITUDE).then_some(Term {
                top: t,
                bottom: b,
                amplitude,
                potential: amplitude / (1.0 + r2),
            })
        })
        .collect();
    out.sort_by(|a, b| b.potential.total_cmp(&a.potential));
    out
}

/// The terms followed over a strip: the union of its windows' terms, each with its
/// largest amplitude and potential, most able to pass for moire first, at most
/// [`MAX_TERMS`].
pub fn strip_terms(per_window: &[Vec<Term>]) -> Vec<Term> {
    let mut out: Vec<Term> = Vec::new();
    for t in per_window.iter().flatten() {
        match out
            .iter_mut()
            .find(|o| o.top == t.top && o.bottom == t.bottom)
        {
            Some(o) => {
                o.amplitude = o.amplitude.max(t.amplitude);
                o.potential = o.potential.max(t.potential);
            }
            None => out.push(*t),
        }
    }
    out.sort_by(|a, b| b.potential.total_cmp(&a.potential));
    out.truncate(MAX_TERMS);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_image_formation_passes_what_the_grid_folds_back() {
        // Low frequencies pass; 0.95 cycles a pixel is mostly averaged away by the
        // 4 x 4 grid; 4 cycles a pixel passes the grid entirely (and folds to DC).
        let b = 2;
        assert!((response(Vector2::new(0.05, 0.0), b) - 0.98).abs() < 0.02);
        let r = response(Vector2::new(0.95, 0.0), b);
        assert!(r > 0.03 && r < 0.08, "{r}");
        assert!(response(Vector2::new(4.0, 0.0), b) > 0.99);
        assert!(response(Vector2::new(2.0, 0.0), b) < 1e-9);
    }

    #[test]
    fn nearest_rounds_like_round_away_from_ties() {
        for x in [
            0.0, 0.3, -0.3, 0.7, -0.7, 1.49, -1.51, 3.94, -7.2, 12345.6, 1e16,
        ] {
            assert_eq!(nearest(x), x.round(), "{x}");
        }
    }

    #[test]
    fn folding_puts_the_fine_ruling_at_0_55_m_on_the_moire() {
        // 0.95 cycles a pixel lands at -0.05 (the moire's conjugate at 0.0475); one at
        // 0.3 cycles a pixel folds at the 2-pixel block rate to -0.2, far from it. The
        // top ruling's term is among those most able to pass for moire, behind the top
        // times the bottom's third harmonic (3.94 cycles a pixel, which the 4 x 4 grid
        // passes whole, a third of the moire, folded to -0.0575).
        let moire = Vector2::new(0.0475, 0.0);
        let f = folded(Vector2::new(0.95, 0.0), 2);
        assert!((f.x + 0.05).abs() < 1e-12 && f.y == 0.0);
        assert!((folded(Vector2::new(0.3, 0.0), 2).x + 0.2).abs() < 1e-12);
        let terms = window_terms(Vector2::new(0.95, 0.0), moire, 2);
        assert_eq!((terms[0].top, terms[0].bottom), (4, 3));
        assert!((terms[0].amplitude - 1.0 / 3.0).abs() < 0.03);
        let top = terms
            .iter()
            .position(|t| (t.top, t.bottom) == (1, 0))
            .unwrap();
        assert!(top < MAX_TERMS && terms[top].potential > 0.5 * terms[top].amplitude);
    }

    #[test]
    fn skipped_block_rows_fold_at_their_own_spacing() {
        // 0.2 cycles a pixel: 2-pixel blocks keep it (under their Nyquist of 0.25),
        // block rows 4 pixels apart fold it to -0.05, next to the moire.
        let f = Vector2::new(0.2, 0.2);
        let g = folded_at(f, [2, 4]);
        assert!(
            (g.x - 0.2).abs() < 1e-12 && (g.y - -0.05).abs() < 1e-12,
            "{g:?}"
        );
        assert_eq!(folded(f, 2), folded_at(f, [2, 2]));
    }

    #[test]
    fn high_harmonics_on_the_grid_lattice_pass_onto_the_moire() {
        // 0.65 m, heading 117 degrees: the top ruling at (-0.5, -1.0) cycles a pixel,
        // 8 times that on the 4-per-pixel sample lattice. The top ruling's 7th
        // harmonic times the bottom's fundamental (order 8 on the top) passes the grid
        // whole and lands next to the moire: the term most able to pass for it.
        let top = Vector2::new(-0.4995, -1.0010);
        let moire = Vector2::new(-0.0214, -0.0429);
        let terms = window_terms(top, moire, 2);
        let t = terms[0];
        assert_eq!((t.top.abs(), t.bottom), (8, 1), "{terms:?}");
        assert!(
            t.amplitude > 0.1 && t.potential > 0.5 * t.amplitude,
            "{t:?}"
        );
    }

    #[test]
    fn terms_have_the_square_waves_amplitudes() {
        let t = all_terms();
        // The sample grid's response, closed form against the plain average.
        for (n, f) in [
            (4usize, 0.3),
            (4, 0.95),
            (2, -1.0),
            (4, 4.0),
            (4, 2.0),
            (3, 3.0),
            (2, 0.1),
        ] {
            let direct = (0..n)
                .map(|i| (TAU * f * ((i as f64 + 0.5) / n as f64 - 0.5)).cos())
                .sum::<f64>()
                / n as f64;
            assert!((grid_response(n, f) - direct).abs() < 1e-9, "{n} {f}");
        }
        // Top ruling alone: (m, n) = (1, 0), pi / 2 times the moire.
        assert!(t.contains(&(1, 0, PI / 2.0)));
        // Sum term (1, 1): as strong as the moire; (3, -1) a third of it.
        assert!(t.contains(&(2, 1, 1.0)));
        // (3, -1), seen as its conjugate (-3, 1): a third of the moire.
        assert!(t.contains(&(-2, 1, 1.0 / 3.0)));
        // No moire (or its harmonics) among them.
        assert!(t.iter().all(|&(top, _, _)| top != 0));
    }
}
