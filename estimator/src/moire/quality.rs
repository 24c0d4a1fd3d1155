//! What a joint fit must pass before its pose is given: the integer and residual
//! checks, the lights' noise as the fit sees it, and the uncertainty gates.

use super::demod::WindowPhase;
use super::fit::{attitude_sigma, FitResult, LightObs};
use super::model::StripModel;
use super::solver::MoireConfig;
use crate::estimate::{Reason, Uncertainty};
use crate::target::Pitch;
use nalgebra::Matrix6;

/// Ratio of the lights' noise in the joint fit to the light stage's claim beyond which
/// the claim is replaced: lights scattering twice as much as their own fit said are
/// disturbed (with 7 and 4 degrees of freedom an honest claim is exceeded that far
/// about one frame in a few hundred).
pub const LIGHT_DISAGREEMENT: f64 = 2.0;

/// The published uncertainty (lens included), or a refusal when the frame's own
/// fringes or the lens's trust leave the pose too loose. The lens's share of the
/// position uncertainty is a bias common to every frame until the lens is better
/// known, so it is gated with a wider margin (1.5 times: three sigma of it within
/// the bar that two sigma of the frame's own noise are held to).
pub fn gate(c: &MoireConfig, fit: &FitResult, total: &Matrix6<f64>) -> Result<Uncertainty, Reason> {
    let own = attitude_sigma(&fit.pose, &fit.conditional);
    let uncertainty = Uncertainty {
        position: [0, 1, 2].map(|k| total[(k, k)].sqrt()),
        attitude: attitude_sigma(&fit.pose, total),
    };
    let position_ok = (0..3).all(|k| {
        let own = fit.conditional[(k, k)];
        let lens = (total[(k, k)] - own).max(0.0);
        (own + 2.25 * lens).sqrt() <= c.max_sigma_position
    });
    if !position_ok
        || !(own[0] <= c.max_sigma_tilt)
        || !(own[1] <= c.max_sigma_tilt)
        || !(own[2] <= c.max_sigma_yaw)
        || uncertainty
            .attitude
            .iter()
            .any(|s| !(*s <= c.max_sigma_angle_lens))
    {
        return Err(Reason::WeakFringes);
    }
    Ok(uncertainty)
}

/// The final integer and quality checks on the joint fit.
pub fn check_final(
    c: &MoireConfig,
    strips: &[StripModel],
    fit: &FitResult,
    windows: &[WindowPhase],
    lights: &[LightObs],
) -> Result<(), Reason> {
    let mut sum = 0.0;
    for l in lights {
        let p = fit.pose.target_to_camera(&l.target);
        let px = fit.camera.project(&p).ok_or(Reason::FitFailed)?;
        sum += (px - l.pixel).norm_squared();
    }
    let rms = (sum / lights.len().max(1) as f64).sqrt();
    if !(rms <= c.max_lights_rms_px) {
        return Err(Reason::IntegerConflict);
    }
    let phase_res = &fit.residuals[2 * lights.len()..];
    for (i, s) in strips.iter().enumerate() {
        let res: Vec<f64> = windows
            .iter()
            .zip(phase_res)
            .filter(|(w, _)| w.strip == i)
            .map(|(_, r)| *r)
            .collect();
        let needed = if s.pitch == Pitch::Fine { 2 } else { 1 };
        if res.len() < needed {
            return Err(Reason::WeakFringes);
        }
        let chi2 = res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64;
        if !(chi2 <= c.max_strip_chi2) {
            return Err(Reason::IntegerConflict);
        }
    }
    Ok(())
}

/// The lights' centroid noise as the joint fit sees it, px: the RMS of their residuals
/// there (10 coordinates; with the rotation and lens pinned by the fringes the lights
/// mostly fix the position, leaving about 7 degrees of freedom), scaled to the noise.
/// The light stage's own RMS has only 4 degrees of freedom and is taken through the
/// camera file; this one also holds any disagreement of the lights with the fringes.
pub fn light_noise(fit: &FitResult, lights: &[LightObs]) -> f64 {
    let n = lights.len().max(1) as f64;
    let sum: f64 = lights
        .iter()
        .zip(fit.residuals.chunks_exact(2))
        .map(|(l, r)| (r[0] * r[0] + r[1] * r[1]) * l.sigma * l.sigma)
        .sum();
    (sum / n).sqrt() * (2.0 * n / 7.0).sqrt()
}
