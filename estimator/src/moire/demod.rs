//! Phase measurement: demodulating a strip's fringes against the predicted phase.
//!
//! For a pose, every pixel block whose ray lands inside the strip (with a margin) has a
//! predicted moire phase `Phi_pred` (exact model). The strip is cut into windows about
//! one moire period long on the target; in each window the brightness is fitted by
//! least squares with `a + b cos Phi_pred + c sin Phi_pred` (plus the third harmonic
//! when the window holds a full period: in linear light the moire of two 50 % rulings
//! is a triangle wave, whose 3rd harmonic, a ninth of the fundamental, is orthogonal
//! to it only over whole periods, and the windows hold 0.8 to 1.2). The small
//! residual phase `eps = atan2(-c, b)` is what the true phase exceeds the predicted one
//! by in that window: the measurement is "absolute phase here = predicted + eps".
//! Fitting over whole periods of the moire rejects what else the brightness carries
//! when it is far from the moire frequency: the mean level, the raw coarse ruling (3 to
//! 9 px lines), most of the aliased fine ruling.
//!
//! Not all of it: the rulings' own terms, folded by the sensor's sampling, can land on
//! the moire (heights and headings where the rulings line up with the pixel grid).
//! [`super::alias`] predicts them from the pose. Every term that could move a window's
//! phase gets a cosine and a sine of its predicted phase, scaled by its predicted
//! strength, with one amplitude per term for the whole strip (its offset is the
//! ruling's, common to the strip) under a prior of the strength the model gives.
//! With [`DemodSettings::nuisance`] those are fitted (the windows' own parameters
//! eliminated) and removed; what they can still do to a window's phase is its `leak`:
//! small where a term is separable from the moire, large where it is not. It comes
//! from the few term amplitudes of the strip, so it is one pattern over the strip's
//! windows (`leak_vec`), which the joint fit weighs as such ([`super::fit`]).

use super::alias::{local_frequencies, strip_terms, window_terms_sampled, Term, MAX_TERMS};
use super::footprint::Footprint;
use super::model::StripModel;
use super::rays::RayTable;
use crate::camera::Camera;
use crate::image::RgbImage;
use crate::motion::RowMotion;
use crate::pose::Pose;
use crate::target::Pitch;
use nalgebra::{DMatrix, DVector, Point2, SMatrix, SVector, Vector2, Vector3};
use std::f64::consts::{PI, TAU};

/// Blocks of one strip beyond which only every other (third, fourth) block row is
/// used: about what a strip covers at 0.45 m on the 640 x 480 eye camera.
pub const MAX_STRIP_BLOCKS: usize = 1200;

/// Most windows along one strip.
pub const MAX_WINDOWS: usize = 16;

/// Nuisance columns: a cosine and a sine for each followed term.
pub const NC: usize = 2 * MAX_TERMS;

/// Prior on a followed term's strip amplitude, per cosine and sine column, in units of
/// the strip's mean moire amplitude (the columns are scaled by the predicted relative
/// strength, so the model says a magnitude of 1 at an unknown phase). Measured in linear
/// light where the data pin a term (sigma < 0.15), the magnitude is 1.0 to 1.3 (median
/// 1.08, 3600 terms of the longflight renders); a ring of radius 1.3 has 0.92 per
/// column, which this Gaussian matches.
const TERM_PRIOR: f64 = 0.9;

/// Least phase, rad, a term must be able to move some window by to be fitted.
const MIN_LEAK: f64 = 0.01;

/// One window's phase measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowPhase {
    /// Index of the strip in the solver's strip list.
    pub strip: usize,
    /// Mean normalised ray of the window's blocks (the table's camera).
    pub ray: Vector2<f64>,
    /// Pixel of that ray in the table's camera.
    pub pixel: Point2<f64>,
    /// Predicted phase along `ray` for the demodulation pose, rad, unwrapped.
    pub predicted: f64,
    /// True minus predicted phase, rad, in (-pi, pi].
    pub residual: f64,
    /// One-sigma of `residual` from the window's own noise, rad.
    pub sigma: f64,
    /// Fringe amplitude (grey units of a block sum).
    pub amplitude: f64,
    /// Blocks used.
    pub count: usize,
    /// Along-strip coordinate of the window's centre on the target, m.
    pub along: f64,
    /// One-sigma phase error, rad, the rulings' folded terms leave in this window:
    /// common to the strip's windows (one amplitude per term and strip), so not to be
    /// averaged down over them. See [`super::alias`].
    pub leak: f64,
    /// The same as a pattern: the window's phase error from the terms is
    /// `leak_vec . z` for one `z ~ N(0, I)` common to the strip, so two windows of a
    /// strip share `leak_vec_k . leak_vec_l` of their errors (`leak` is its norm).
    pub leak_vec: [f64; NC],
    /// One-sigma of `residual` from the window's own noise alone, rad, on top of which
    /// the joint fit takes the leak as correlated over the strip (`sigma` as given by
    /// [`demodulate`]; the solver floors it and, when it folds the leak into `sigma`,
    /// keeps this as it is).
    pub noise: f64,
}

/// How to cut a strip into windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemodSettings {
    /// Distance kept from the strip's edges, m.
    pub margin: f64,
    /// Fit the third harmonic as well, when a window holds a full period.
    pub third_harmonic: bool,
    /// Fit the rulings' predicted folded terms (one amplitude per term over the strip)
    /// and remove them; off, their predicted leakage only goes into `leak`.
    pub nuisance: bool,
    /// Follow the rulings' terms at all; off, a plain moire fit (a first look at a pose
    /// still to be refined, at a fraction of the cost).
    pub terms: bool,
    /// A rolling shutter's motion: each block row is predicted (which target point
    /// its blocks see, what phase) from the pose moved on to that row's time, so the
    /// residuals are those of the middle row's frame ([`crate::motion`]).
    pub motion: Option<RowMotion>,
}

/// Per-window sums of the moire normal equations.
#[derive(Clone, Copy)]
struct Acc<const P: usize> {
    ata: SMatrix<f64, P, P>,
    atb: SVector<f64, P>,
    bb: f64,
    n: usize,
    ray: Vector2<f64>,
    phi_min: f64,
    phi_max: f64,
    /// Moire basis times each term column, term columns' products and their
    /// products with the brightness (unscaled by the terms' strengths).
    cross: [SVector<f64, P>; NC],
    dd: [[f64; NC]; NC],
    g: [f64; NC],
}

impl<const P: usize> Acc<P> {
    fn new() -> Self {
        Acc {
            ata: SMatrix::zeros(),
            atb: SVector::zeros(),
            bb: 0.0,
            n: 0,
            ray: Vector2::zeros(),
            phi_min: f64::INFINITY,
            phi_max: f64::NEG_INFINITY,
            cross: [SVector::zeros(); NC],
            dd: [[0.0; NC]; NC],
            g: [0.0; NC],
        }
    }
}

/// Demodulates one strip for one pose; returns its usable windows (possibly none).
pub fn demodulate(
    image: &RgbImage,
    table: &RayTable,
    camera: &Camera,
    pose: &Pose,
    strip_index: usize,
    strip: &StripModel,
    settings: &DemodSettings,
) -> Vec<WindowPhase> {
    let h = pose.position.z;
    let usable = strip.end - strip.start - 2.0 * settings.margin;
    if !(h > 0.0) || usable <= 0.0 {
        return Vec::new();
    }
    let period = strip.period_on_target(h);
    let count = ((usable / period).floor() as usize).clamp(1, MAX_WINDOWS);
    let full_periods = usable / period >= 0.95;
    let job = Job {
        image,
        table,
        camera,
        pose,
        strip_index,
        strip,
        settings,
        count,
    };
    if settings.third_harmonic && full_periods {
        job.run::<5>()
    } else {
        job.run::<3>()
    }
}

/// One strip's demodulation.
struct Job<'a, 'b> {
    image: &'a RgbImage<'b>,
    table: &'a RayTable,
    camera: &'a Camera,
    pose: &'a Pose,
    strip_index: usize,
    strip: &'a StripModel,
    settings: &'a DemodSettings,
    count: usize,
}

/// One window's moire-only solution, and its term columns scaled by the strengths.
struct Solved<const P: usize> {
    chol: nalgebra::Cholesky<f64, nalgebra::Const<P>>,
    inv: SMatrix<f64, P, P>,
    cross: DMatrix<f64>,
    dd: DMatrix<f64>,
    g: DVector<f64>,
    amplitude: f64,
    var: f64,
    /// Phase change per unit change of the window's right-hand side.
    dir: SVector<f64, P>,
}

impl Job<'_, '_> {
    fn run<const P: usize>(&self) -> Vec<WindowPhase> {
        let (strip, settings, count) = (self.strip, self.settings, self.count);
        // Under a rolling shutter the rows see the strip up to `spread` away from where
        // the middle row does: the outline is widened by that, the exact test is per row.
        let spread = settings.motion.map_or(0.0, |m| m.position_spread());
        let Some(footprint) = Footprint::of_strip(
            self.camera,
            self.table,
            self.pose,
            strip,
            settings.margin - spread,
        ) else {
            return Vec::new();
        };
        let half_block = (self.table.block() as f64 - 1.0) / 2.0;
        let row_view = |by: usize| {
            let pose = match &settings.motion {
                Some(mo) => {
                    let row = (by * self.table.block()) as f64 + half_block;
                    mo.rate.advance(self.pose, mo.row_offset_s(row))
                }
                None => *self.pose,
            };
            (*pose.rotation.to_rotation_matrix().matrix(), pose.position)
        };
        let first = strip.start + settings.margin;
        let width = (strip.end - strip.start - 2.0 * settings.margin) / count as f64;
        let centre = |k: usize| first + (k as f64 + 0.5) * width;
        // A strip seen from close by covers thousands of blocks, far more than its
        // windows' precision needs: every `row_step`-th block row then serves (the
        // terms' folding takes the wider row spacing).
        let blocks: usize = footprint.rows().map(|(_, span)| span.len()).sum();
        let row_step = blocks.div_ceil(MAX_STRIP_BLOCKS).clamp(1, 4);
        // The rulings' terms this strip's windows pass, predicted at their centres.
        let across = 0.5 * (strip.band[0] + strip.band[1]);
        let per_window: Vec<Vec<Term>> = (0..count)
            .filter(|_| settings.terms)
            .map(|k| {
                local_frequencies(self.camera, self.pose, strip, centre(k), across)
                    .map(|(t, m)| window_terms_sampled(t, m, self.table.block(), row_step))
                    .unwrap_or_default()
            })
            .collect();
        let per_window = if settings.terms {
            per_window
        } else {
            vec![Vec::new(); count]
        };
        let terms = strip_terms(&per_window);
        let nc = 2 * terms.len();
        let ruling = TAU / strip.wavelength;
        let order = |k: i32| (k.unsigned_abs() as usize).min(MAX_ORDER);
        let max_top = terms.iter().map(|t| order(t.top)).max().unwrap_or(0);
        let max_bottom = terms.iter().map(|t| order(t.bottom)).max().unwrap_or(0);
        let mut top_pow = [(0.0, 1.0); MAX_ORDER + 1];
        let mut bottom_pow = [(0.0, 1.0); MAX_ORDER + 1];
        let mut acc = [Acc::<P>::new(); MAX_WINDOWS];
        for (by, span) in footprint.rows().filter(|(by, _)| by % row_step == 0) {
            let (m, c) = row_view(by);
            for bx in span {
                let n = self.table.ray(bx, by);
                let ray = m * Vector3::new(n.x, n.y, 1.0);
                if ray.z >= -1e-9 {
                    continue;
                }
                let t = -c.z / ray.z;
                let q = Vector2::new(c.x + t * ray.x, c.y + t * ray.y);
                let (along, across) = strip.coords(q);
                if !strip.inside(along, across, settings.margin) {
                    continue;
                }
                let k = (((along - first) / width) as usize).min(count - 1);
                let Some(phi) = strip.phase(&ray) else {
                    continue;
                };
                let grey = self.table.block_grey(self.image, bx, by);
                let (s, co) = phi.sin_cos();
                let mut basis = SVector::<f64, P>::zeros();
                basis[0] = 1.0;
                basis[1] = co;
                basis[2] = s;
                if P >= 5 {
                    basis[3] = co * (4.0 * co * co - 3.0);
                    basis[4] = s * (3.0 - 4.0 * s * s);
                }
                let a = &mut acc[k];
                if nc > 0 {
                    // Each term's phase here: the top ruling's times its order plus
                    // the moire's times the bottom ruling's order.
                    // The phasors by integer powers of e^(i rho) and e^(i Phi): one
                    // sin_cos a block instead of one a term.
                    let rho = ruling * (along - strip.start);
                    powers(rho.sin_cos(), &mut top_pow[..=max_top]);
                    powers((s, co), &mut bottom_pow[..=max_bottom]);
                    let mut v = [0.0; NC];
                    for (j, t) in terms.iter().enumerate() {
                        let (sa, ca) = top_pow[order(t.top)];
                        let sa = if t.top < 0 { -sa } else { sa };
                        let (sb, cb) = bottom_pow[order(t.bottom)];
                        let sb = if t.bottom < 0 { -sb } else { sb };
                        v[2 * j] = ca * cb - sa * sb;
                        v[2 * j + 1] = sa * cb + ca * sb;
                    }
                    for i in 0..nc {
                        a.cross[i] += basis * v[i];
                        a.g[i] += grey * v[i];
                        for j in i..nc {
                            a.dd[i][j] += v[i] * v[j];
                        }
                    }
                }
                // Only the upper triangle is accumulated; mirrored before solving.
                for i in 0..P {
                    for j in i..P {
                        a.ata[(i, j)] += basis[i] * basis[j];
                    }
                    a.atb[i] += basis[i] * grey;
                }
                a.bb += grey * grey;
                a.n += 1;
                a.ray += n;
                a.phi_min = a.phi_min.min(phi);
                a.phi_max = a.phi_max.max(phi);
            }
        }
        let mut solved: Vec<Option<Solved<P>>> = (0..count)
            .map(|k| solve_window(&acc[k], &terms, &per_window[k]))
            .collect();
        let keep = leaking_columns(&solved, nc);
        for s in solved.iter_mut().flatten() {
            s.cross = s.cross.select_columns(&keep);
            s.dd = s.dd.select_rows(&keep).select_columns(&keep);
            s.g = s.g.select_rows(&keep);
        }
        let nc = keep.len();
        let (amps, cov) = self.strip_amplitudes(&acc, &solved, nc);
        // cov = L L^T: a window's leak pattern is L^T e (see `finish`).
        let factor = cov.clone().cholesky().map(|c| c.l());
        let mut out = Vec::with_capacity(count);
        for (k, sol) in solved.iter().enumerate() {
            if let Some(sol) = sol {
                let f = factor.as_ref();
                if let Some(w) = self.finish(&acc[k], sol, centre(k), &amps, &cov, f) {
                    out.push(w);
                }
            }
        }
        out
    }

    /// The strip's term amplitudes (with their covariance) by eliminating every
    /// window's own moire parameters: zero with the prior's covariance when the
    /// terms are only to be accounted for, not removed.
    fn strip_amplitudes<const P: usize>(
        &self,
        acc: &[Acc<P>],
        solved: &[Option<Solved<P>>],
        nc: usize,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let used: Vec<(usize, &Solved<P>)> = solved
            .iter()
            .enumerate()
            .filter_map(|(k, s)| s.as_ref().map(|s| (k, s)))
            .collect();
        let zero = (DVector::zeros(nc), DMatrix::zeros(nc, nc));
        if nc == 0 || used.is_empty() {
            return zero;
        }
        let nw = used.len() as f64;
        let var = used.iter().map(|(_, s)| s.var).sum::<f64>() / nw;
        let amp = used.iter().map(|(_, s)| s.amplitude).sum::<f64>() / nw;
        let prior = (TERM_PRIOR * amp).powi(2);
        if !self.settings.nuisance {
            return (zero.0, DMatrix::identity(nc, nc) * prior);
        }
        let mut sm = DMatrix::identity(nc, nc) * (var / prior);
        let mut r = DVector::zeros(nc);
        for (k, s) in &used {
            let w = DMatrix::from_fn(P, nc, |i, j| s.cross[(i, j)]);
            let inv = DMatrix::from_fn(P, P, |i, j| s.inv[(i, j)]);
            let atb = DVector::from_fn(P, |i, _| acc[*k].atb[i]);
            let iw = &inv * &w;
            sm += &s.dd - w.transpose() * &iw;
            r += &s.g - iw.transpose() * atb;
        }
        let Some(ch) = sm.clone().cholesky() else {
            return (zero.0, DMatrix::identity(nc, nc) * prior);
        };
        let a = ch.solve(&r);
        let cov = ch.inverse() * var;
        (a, cov)
    }

    fn finish<const P: usize>(
        &self,
        a: &Acc<P>,
        s: &Solved<P>,
        along: f64,
        amps: &DVector<f64>,
        cov: &DMatrix<f64>,
        factor: Option<&DMatrix<f64>>,
    ) -> Option<WindowPhase> {
        let nc = amps.len();
        // The window's moire parameters with the strip's terms taken out.
        let mut rhs = a.atb;
        let mut bb = a.bb;
        if nc > 0 && self.settings.nuisance {
            for i in 0..P {
                rhs[i] -= (0..nc).map(|j| s.cross[(i, j)] * amps[j]).sum::<f64>();
            }
            bb += -2.0 * s.g.dot(amps) + amps.dot(&(&s.dd * amps));
        }
        let x = s.chol.solve(&rhs);
        let rss = (bb - x.dot(&rhs)).max(0.0);
        let mut var = rss / (a.n - P) as f64;
        if self.strip.pitch == Pitch::Coarse {
            // The coarse rulings (5 mm) image at a fraction of a cycle a pixel: their
            // terms fold far from the coarse moire and take mostly what is not moire.
            // The noise stays the moire-only fit's, which also holds the unmodelled
            // shape of a window shorter than a period.
            var = var.max(s.var);
        }
        let (b, c) = (x[1], x[2]);
        let amplitude = (b * b + c * c).sqrt();
        if !(amplitude > 0.0) || !amplitude.is_finite() {
            return None;
        }
        // Covariance of (b, c) is var * inv[1..3, 1..3]; project it on the phase.
        let inv = &s.inv;
        let (cb, cc) = (c / amplitude, -b / amplitude);
        let var_phase = var
            * (inv[(1, 1)] * cb * cb + 2.0 * inv[(1, 2)] * cb * cc + inv[(2, 2)] * cc * cc)
            / (amplitude * amplitude);
        // What the terms' amplitudes' uncertainty does to the phase, through the
        // part of each term the window's moire columns take.
        let mut leak2 = 0.0;
        let mut leak_vec = [0.0; NC];
        if nc > 0 {
            let d = SVector::<f64, P>::from_fn(|i, _| inv[(1, i)] * cb + inv[(2, i)] * cc);
            let e = DVector::from_fn(nc, |j, _| (0..P).map(|i| d[i] * s.cross[(i, j)]).sum());
            leak2 = e.dot(&(cov * &e)) / (amplitude * amplitude);
            if let Some(l) = factor {
                let v = l.transpose() * &e / amplitude;
                leak_vec[..nc].copy_from_slice(v.as_slice());
            }
        }
        let ray = a.ray / a.n as f64;
        let dir = self.pose.rotation * Vector3::new(ray.x, ray.y, 1.0);
        let predicted = self.strip.phase(&dir)?;
        Some(WindowPhase {
            strip: self.strip_index,
            ray,
            pixel: self.camera.normalized_to_pixel(ray),
            predicted,
            residual: (-c).atan2(b),
            sigma: var_phase.sqrt(),
            amplitude,
            count: a.n,
            along,
            leak: leak2.sqrt(),
            leak_vec,
            noise: var_phase.sqrt(),
        })
    }
}

/// Most harmonic order of a term's phase on either ruling ([`super::alias`]'s terms
/// reach twice its highest harmonic on the top ruling).
const MAX_ORDER: usize = 32;
const _: () = assert!(2 * super::alias::MAX_HARMONIC as usize <= MAX_ORDER);

/// `out[k] = (sin k x, cos k x)` for every k of `out`, from `(sin x, cos x)`.
#[inline]
fn powers(unit: (f64, f64), out: &mut [(f64, f64)]) {
    let mut p = (0.0, 1.0);
    for o in out.iter_mut() {
        *o = p;
        p = (p.0 * unit.1 + p.1 * unit.0, p.1 * unit.1 - p.0 * unit.0);
    }
}

/// The term columns (cosine and sine of a term together) that could move some
/// window's phase by more than [`MIN_LEAK`] under their prior: the only ones worth
/// fitting, since a term the windows' fits are blind to cannot bias them.
fn leaking_columns<const P: usize>(solved: &[Option<Solved<P>>], nc: usize) -> Vec<usize> {
    let mut keep = Vec::new();
    for j in (0..nc).step_by(2) {
        let leaks = solved.iter().flatten().any(|s| {
            let e = |c: usize| (0..P).map(|i| s.dir[i] * s.cross[(i, c)]).sum::<f64>();
            TERM_PRIOR * s.amplitude * e(j).hypot(e(j + 1)) > MIN_LEAK
        });
        if leaks {
            keep.extend([j, j + 1]);
        }
    }
    keep
}

/// A window's moire-only fit (enough blocks and most of a fringe period, or `None`),
/// and its term columns scaled by the terms' predicted strengths in this window.
fn solve_window<const P: usize>(a: &Acc<P>, terms: &[Term], own: &[Term]) -> Option<Solved<P>> {
    if a.n < 3 * P || a.phi_max - a.phi_min < 0.6 * PI {
        return None;
    }
    let mut ata = a.ata;
    for i in 0..P {
        for j in 0..i {
            ata[(i, j)] = ata[(j, i)];
        }
    }
    let chol = ata.cholesky()?;
    let x = chol.solve(&a.atb);
    let var = (a.bb - x.dot(&a.atb)).max(0.0) / (a.n - P) as f64;
    let amplitude = (x[1] * x[1] + x[2] * x[2]).sqrt();
    let inv = chol.inverse();
    let (cb, cc) = (x[2] / amplitude, -x[1] / amplitude);
    let dir = SVector::<f64, P>::from_fn(|i, _| (inv[(1, i)] * cb + inv[(2, i)] * cc) / amplitude);
    let nc = 2 * terms.len();
    let scale: Vec<f64> = terms
        .iter()
        .flat_map(|t| {
            let s = own
                .iter()
                .find(|o| o.top == t.top && o.bottom == t.bottom)
                .map_or(0.0, |o| o.amplitude);
            [s, s]
        })
        .collect();
    let cross = DMatrix::from_fn(P, nc, |i, j| a.cross[j][i] * scale[j]);
    let dd = DMatrix::from_fn(nc, nc, |i, j| {
        let (lo, hi) = (i.min(j), i.max(j));
        a.dd[lo][hi] * scale[i] * scale[j]
    });
    let g = DVector::from_fn(nc, |i, _| a.g[i] * scale[i]);
    Some(Solved {
        inv,
        dir,
        chol,
        cross,
        dd,
        g,
        amplitude,
        var,
    })
}
