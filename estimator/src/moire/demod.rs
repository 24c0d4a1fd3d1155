//! Phase measurement: demodulating a strip's fringes against the predicted phase.
//!
//! For a pose, every pixel block whose ray lands inside the strip (with a margin) has a
//! predicted moire phase `Phi_pred` (exact model). The strip is cut into windows about
//! one moire period long on the target; in each window the brightness is fitted by
//! least squares with `a + b cos Phi_pred + c sin Phi_pred` (plus the second harmonic
//! when the window holds a full period, for the gamma-bent triangle wave). The small
//! residual phase `eps = atan2(-c, b)` is what the true phase exceeds the predicted one
//! by in that window: the measurement is "absolute phase here = predicted + eps".
//! Fitting over whole periods of the moire rejects what else the brightness carries:
//! the mean level, the raw coarse ruling (3 to 9 px lines) and the aliased fine ruling,
//! all far from the moire frequency.

use super::footprint::Footprint;
use super::model::StripModel;
use super::rays::RayTable;
use crate::camera::Camera;
use crate::image::RgbImage;
use crate::pose::Pose;
use nalgebra::{Point2, SMatrix, SVector, Vector2, Vector3};

/// Most windows along one strip.
pub const MAX_WINDOWS: usize = 16;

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
}

/// How to cut a strip into windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemodSettings {
    /// Distance kept from the strip's edges, m.
    pub margin: f64,
    /// Fit the second harmonic as well, when a window holds a full period.
    pub second_harmonic: bool,
    /// Fit the raw rulings (top and bottom) as nuisance terms: near the height where the
    /// fine ruling images at one pixel per line, the sensor aliases it to a frequency
    /// close to the moire's, and unmodelled it biases the phase.
    pub rulings: bool,
}

#[derive(Clone, Copy)]
struct Acc<const P: usize> {
    ata: SMatrix<f64, P, P>,
    atb: SVector<f64, P>,
    bb: f64,
    n: usize,
    ray: Vector2<f64>,
    phi_min: f64,
    phi_max: f64,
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
    if settings.second_harmonic && full_periods && settings.rulings {
        run::<9>(
            image,
            table,
            camera,
            pose,
            strip_index,
            strip,
            settings,
            count,
        )
    } else if settings.second_harmonic && full_periods {
        run::<5>(
            image,
            table,
            camera,
            pose,
            strip_index,
            strip,
            settings,
            count,
        )
    } else {
        run::<3>(
            image,
            table,
            camera,
            pose,
            strip_index,
            strip,
            settings,
            count,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn run<const P: usize>(
    image: &RgbImage,
    table: &RayTable,
    camera: &Camera,
    pose: &Pose,
    strip_index: usize,
    strip: &StripModel,
    settings: &DemodSettings,
    count: usize,
) -> Vec<WindowPhase> {
    let Some(footprint) = Footprint::of_strip(camera, table, pose, strip, settings.margin) else {
        return Vec::new();
    };
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let c = pose.position;
    let first = strip.start + settings.margin;
    let width = (strip.end - strip.start - 2.0 * settings.margin) / count as f64;
    let mut acc = [Acc::<P>::new(); MAX_WINDOWS];
    let ruling = std::f64::consts::TAU / strip.wavelength;
    for (by, span) in footprint.rows() {
        for bx in span {
            let n = table.ray(bx, by);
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
            let grey = table.block_grey(image, bx, by);
            let (s, co) = phi.sin_cos();
            let mut basis = SVector::<f64, P>::zeros();
            basis[0] = 1.0;
            basis[1] = co;
            basis[2] = s;
            if P >= 5 {
                basis[3] = co * co - s * s;
                basis[4] = 2.0 * s * co;
            }
            if P == 9 {
                // Top ruling at the block centre, and the bottom one seen through the
                // stack (its phase is the top's plus the moire phase).
                let (st, ct) = (ruling * (along - strip.start)).sin_cos();
                basis[5] = ct;
                basis[6] = st;
                basis[7] = ct * co - st * s;
                basis[8] = st * co + ct * s;
            }
            let a = &mut acc[k];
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
    let mut out = Vec::with_capacity(count);
    for (k, a) in acc.iter().take(count).enumerate() {
        if let Some(w) = finish(
            a,
            strip_index,
            strip,
            pose,
            camera,
            first + (k as f64 + 0.5) * width,
        ) {
            out.push(w);
        }
    }
    out
}

fn finish<const P: usize>(
    a: &Acc<P>,
    strip_index: usize,
    strip: &StripModel,
    pose: &Pose,
    camera: &Camera,
    along: f64,
) -> Option<WindowPhase> {
    // A window must hold enough blocks and most of a fringe period for a phase.
    if a.n < 3 * P || a.phi_max - a.phi_min < 0.6 * std::f64::consts::PI {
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
    let rss = (a.bb - x.dot(&a.atb)).max(0.0);
    let dof = (a.n - P) as f64;
    let var = rss / dof;
    let (b, c) = (x[1], x[2]);
    let amplitude = (b * b + c * c).sqrt();
    if !(amplitude > 0.0) || !amplitude.is_finite() {
        return None;
    }
    // Covariance of (b, c) is var * inv(ata)[1..3, 1..3]; project it on the phase direction.
    let inv = chol.inverse();
    let (cb, cc) = (c / amplitude, -b / amplitude);
    let var_phase = var
        * (inv[(1, 1)] * cb * cb + 2.0 * inv[(1, 2)] * cb * cc + inv[(2, 2)] * cc * cc)
        / (amplitude * amplitude);
    let ray = a.ray / a.n as f64;
    let dir = pose.rotation * Vector3::new(ray.x, ray.y, 1.0);
    let predicted = strip.phase(&dir)?;
    Some(WindowPhase {
        strip: strip_index,
        ray,
        pixel: camera.normalized_to_pixel(ray),
        predicted,
        residual: (-c).atan2(b),
        sigma: var_phase.sqrt(),
        amplitude,
        count: a.n,
        along,
    })
}
