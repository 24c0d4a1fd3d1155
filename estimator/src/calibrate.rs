//! Target calibration (thesis section 3.3): each strip's refraction factor k and layer
//! misalignment psi, from frames taken at known poses.
//!
//! At a known pose every window of a strip has an exactly predicted phase; what the
//! image shows differs from it by `eps = (s_true - s_file) E + (psi_true - psi_file)`,
//! where `E` is the phase excursion the exact stack gives that ray (the model's phase
//! without psi, per unit of `s = k_nominal / k`). So one weighted straight-line fit of
//! `eps` against `E`, over all windows of all frames, gives both corrections of a strip.
//! The residuals are unwrapped about their circular mean first, so any misalignment
//! (even near pi) is recovered; `k` must be within a few percent of the file's.

// `!(x > limit)` rejects NaN along with out-of-range values, on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::camera::Camera;
use crate::image::RgbImage;
use crate::moire::demod::{demodulate, DemodSettings};
use crate::moire::fit::wrap;
use crate::moire::model::StripModel;
use crate::moire::rays::RayTable;
use crate::pose::Pose;
use crate::target::Target;

/// One window of one frame, reduced to what the strip's line fit needs.
#[derive(Debug, Clone, Copy)]
struct Sample {
    excursion: f64,
    residual: f64,
    sigma: f64,
}

/// Per-strip outcome, with the residuals before and after (RMS of the window phase
/// residuals at the reference poses, rad).
#[derive(Debug, Clone, PartialEq)]
pub struct StripCalibration {
    pub name: String,
    pub windows: usize,
    pub k_before: f64,
    pub k_after: f64,
    pub psi_before: f64,
    pub psi_after: f64,
    pub rms_before: f64,
    pub rms_after: f64,
    /// False when k was asked for but the windows' phase excursions spread too little
    /// to fit it (the poses were too alike): psi was fitted alone, k kept.
    pub k_fitted: bool,
}

/// Why a calibration could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("strip `{0}`: no usable window in any frame (is it in view at the reference poses?)")]
    NoWindows(String),
    #[error("strip `{0}`: the windows' phases cannot be fitted (no weight)")]
    NoSpread(String),
    #[error("strip `{name}`: fitted k = {k:.4} is implausible (the file's k is too far off)")]
    BadK { name: String, k: f64 },
}

/// Collects window phases at reference poses, then fits each strip.
pub struct Calibrator {
    camera: Camera,
    target: Target,
    strips: Vec<StripModel>,
    table: RayTable,
    samples: Vec<Vec<Sample>>,
    /// Fit k as well as psi (otherwise psi only).
    pub fit_k: bool,
    /// Strip margin, m.
    pub margin: f64,
}

impl Calibrator {
    pub fn new(camera: Camera, target: Target) -> Calibrator {
        let strips = StripModel::of_target(&target);
        let table = RayTable::for_strips(&camera, &strips);
        let n = strips.len();
        Calibrator {
            camera,
            target,
            strips,
            table,
            samples: vec![Vec::new(); n],
            fit_k: true,
            margin: 0.002,
        }
    }

    /// Adds one frame taken at `reference`; returns the windows it contributed.
    pub fn add_frame(&mut self, image: &RgbImage, reference: &Pose) -> usize {
        if image.width() != self.camera.width() as usize
            || image.height() != self.camera.height() as usize
            || !reference.is_finite()
        {
            return 0;
        }
        let footprint = reference.position.z * self.table.block() as f64 / self.camera.focal().0;
        let settings = DemodSettings {
            margin: self.margin + 0.75 * footprint,
            third_harmonic: true,
            nuisance: false,
            terms: true,
            motion: None,
        };
        let mut added = 0;
        for (i, s) in self.strips.iter().enumerate() {
            for w in demodulate(image, &self.table, &self.camera, reference, i, s, &settings) {
                self.samples[i].push(Sample {
                    excursion: (w.predicted - s.phase_offset) / s.k_scale,
                    residual: w.residual,
                    sigma: w.sigma.max(0.005),
                });
                added += 1;
            }
        }
        added
    }

    /// Fits every strip; returns the calibrated target and the per-strip report.
    pub fn solve(&self) -> Result<(Target, Vec<StripCalibration>), CalibrationError> {
        let mut target = self.target.clone();
        let mut report = Vec::new();
        for (i, strip) in self.strips.iter().enumerate() {
            let samples = &self.samples[i];
            if samples.is_empty() {
                return Err(CalibrationError::NoWindows(strip.name.clone()));
            }
            let (s, c) = samples.iter().fold((0.0, 0.0), |(s, c), x| {
                (s + x.residual.sin(), c + x.residual.cos())
            });
            let centre = s.atan2(c);
            let eps: Vec<f64> = samples
                .iter()
                .map(|x| centre + wrap(x.residual - centre))
                .collect();
            // A strip seen from too alike poses cannot tell k from psi: psi alone then.
            let with_k = self
                .fit_k
                .then(|| weighted_line(samples, &eps, true))
                .flatten();
            let k_fitted = with_k.is_some();
            let (slope, offset) = with_k
                .or_else(|| weighted_line(samples, &eps, false))
                .ok_or_else(|| CalibrationError::NoSpread(strip.name.clone()))?;
            let rms = |f: &dyn Fn(usize) -> f64| {
                (eps.iter()
                    .enumerate()
                    .map(|(k, e)| (e - f(k)).powi(2))
                    .sum::<f64>()
                    / eps.len() as f64)
                    .sqrt()
            };
            let rms_before = rms(&|_| 0.0);
            let rms_after = rms(&|k| slope * samples[k].excursion + offset);
            let k_scale = strip.k_scale + slope;
            let k_nominal = self.target.stack.nominal_k();
            let k_after = k_nominal / k_scale;
            if !(k_after.is_finite() && (0.5..=3.0).contains(&k_after)) {
                return Err(CalibrationError::BadK {
                    name: strip.name.clone(),
                    k: k_after,
                });
            }
            let psi_after = wrap(strip.phase_offset + offset);
            if let Some(g) = target.gratings.iter_mut().find(|g| g.name == strip.name) {
                report.push(StripCalibration {
                    name: strip.name.clone(),
                    windows: samples.len(),
                    k_before: g.k,
                    k_after,
                    psi_before: g.phase_offset,
                    psi_after,
                    rms_before,
                    rms_after,
                    k_fitted,
                });
                g.k = k_after;
                g.phase_offset = psi_after;
            }
        }
        Ok((target, report))
    }
}

/// Weighted least squares `eps = slope * E + offset` (slope 0 unless `fit_slope`).
fn weighted_line(samples: &[Sample], eps: &[f64], fit_slope: bool) -> Option<(f64, f64)> {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (x, e) in samples.iter().zip(eps) {
        let w = 1.0 / (x.sigma * x.sigma);
        sw += w;
        sx += w * x.excursion;
        sy += w * e;
        sxx += w * x.excursion * x.excursion;
        sxy += w * x.excursion * e;
    }
    if !(sw > 0.0) || !sw.is_finite() {
        return None;
    }
    if !fit_slope {
        return Some((0.0, sy / sw));
    }
    let det = sw * sxx - sx * sx;
    // The excursions must spread over at least a radian for a slope.
    if !(det > 1e-12 * sw * sw) || (sxx / sw - (sx / sw).powi(2)).sqrt() < 1.0 {
        return None;
    }
    let slope = (sw * sxy - sx * sy) / det;
    let offset = (sy - slope * sx) / sw;
    Some((slope, offset))
}
