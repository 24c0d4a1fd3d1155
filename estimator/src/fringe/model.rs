//! The moire phase of one strip as a function of where the camera is: the exact
//! refraction of CONVENTIONS.md, with the strip's calibrated k and phase offset.
//!
//! Derivation. The camera centre is `c = (c_s, c_n, h)` in strip coordinates (s along
//! the strip's axis, n across it, h above the top layer). The ray through the top-layer
//! point (s, n, 0) leaves the vertical at tan(a) = rho / h, rho = |(s - c_s, n - c_n)|,
//! and meets the bottom layer displaced horizontally by D(tan a) away from the camera;
//! along s that is `delta = D (s - c_s) / rho = (D / tan a) (s - c_s) / h`. The top and
//! bottom rulings pass light together best where `2 pi delta / L + psi = 0 (mod 2 pi)`,
//! so the moire phase is
//!
//! ```text
//!   Phi(s, n; c) = 2 pi R(tan^2 a) (s - c_s) / (h L) + psi,    R = D / tan(a).
//! ```
//!
//! `R` is smooth and even in tan(a) and tends to d / k at normal incidence, giving the
//! thesis's eq. 2.15 `Phi = 2 pi d (s - c_s) / (k L h) + psi` and its on-target period
//! k L h / d (eq. 2.14 once scaled to pixels by f / h). The strip's calibrated k sets R
//! at normal incidence; the stack's exact refraction gives how R falls with the angle
//! (a few per cent at 30 degrees, which would otherwise bias X by millimetres).
//! The phase depends on the camera *position only*: rotating the camera moves where the
//! strip is in the image, not the phase at a given target point.

use crate::target::{Axis, Grating, Stack};
use nalgebra::{Vector2, Vector3};
use std::f64::consts::PI;

/// One strip's moire phase model.
#[derive(Debug, Clone, PartialEq)]
pub struct StripPhase {
    pub name: String,
    pub axis: Axis,
    /// Ruling wavelength L, metres.
    pub wavelength: f64,
    pub start: f64,
    pub end: f64,
    pub band: [f64; 2],
    /// psi, radians.
    pub phase_offset: f64,
    /// 2t, n, d - 2t of the stack, and the scale making R(0) = d / k of this strip.
    two_t: f64,
    index: f64,
    air: f64,
    scale: f64,
}

impl StripPhase {
    pub fn new(g: &Grating, stack: &Stack) -> StripPhase {
        let two_t = 2.0 * stack.acrylic_thickness;
        let index = stack.acrylic_index;
        let air = stack.separation - two_t;
        let r0 = two_t / index + air; // = d / k_nominal
        let scale = stack.separation / (g.k * r0);
        StripPhase {
            name: g.name.clone(),
            axis: g.axis,
            wavelength: g.wavelength,
            start: g.start,
            end: g.end,
            band: g.band,
            phase_offset: g.phase_offset,
            two_t,
            index,
            air,
            scale,
        }
    }

    /// Centre of the band across the strip.
    pub fn band_centre(&self) -> f64 {
        0.5 * (self.band[0] + self.band[1])
    }

    /// (along, across) coordinates of a target point or of the camera's horizontal position.
    pub fn coords(&self, p: Vector2<f64>) -> (f64, f64) {
        self.axis.split(p)
    }

    /// The target point of strip coordinates (along, across).
    pub fn point(&self, along: f64, across: f64) -> Vector2<f64> {
        self.axis.join(along, across)
    }

    /// R = D / tan(a) of this strip and dR / d(tan^2 a), at q = tan^2 a.
    /// tan(b) / tan(a) = cos(a) / sqrt(n^2 - sin^2 a) = 1 / sqrt(n^2 (1 + q) - q).
    fn ratio(&self, q: f64) -> (f64, f64) {
        let n2 = self.index * self.index;
        let m = n2 * (1.0 + q) - q;
        let inv = 1.0 / m.sqrt();
        let r = self.two_t * inv + self.air;
        let dr = -0.5 * self.two_t * (n2 - 1.0) * inv / m;
        (self.scale * r, self.scale * dr)
    }

    /// Moire period on the target at normal incidence, k L h / d (metres).
    pub fn period_on_target(&self, h: f64) -> f64 {
        self.wavelength * h / self.ratio(0.0).0
    }

    /// Phi at the target point (along, across) seen from camera centre `c` (target
    /// frame), radians, unwrapped (continuous in `c`). NaN when h <= 0.
    pub fn phase(&self, c: &Vector3<f64>, along: f64, across: f64) -> f64 {
        let h = c.z;
        if h <= 0.0 {
            return f64::NAN;
        }
        let (ca, cn) = self.coords(c.xy());
        let (da, dn) = (along - ca, across - cn);
        let (r, _) = self.ratio((da * da + dn * dn) / (h * h));
        2.0 * PI * r * da / (h * self.wavelength) + self.phase_offset
    }

    /// Phase at the strip start on the band centre: the quantity of eq. 2.15-2.16.
    pub fn start_phase(&self, c: &Vector3<f64>) -> f64 {
        self.phase(c, self.start, self.band_centre())
    }

    /// Eq. 2.16, exact: the camera's coordinate along the strip's axis such that the
    /// unwrapped phase at (along, across) is `phase`, the camera's across coordinate
    /// and height being `c_across` and `h`. Newton on `R(q) da = (phase - psi) h L / 2 pi`
    /// from the small-angle solution; R(q) da is monotonic in da for any angle < 80 deg.
    pub fn solve_camera_along(
        &self,
        phase: f64,
        along: f64,
        across: f64,
        c_across: f64,
        h: f64,
    ) -> Option<f64> {
        if !(h > 0.0 && phase.is_finite() && c_across.is_finite()) {
            return None;
        }
        let rhs = (phase - self.phase_offset) * h * self.wavelength / (2.0 * PI);
        let dn = across - c_across;
        let mut da = rhs / self.ratio(0.0).0;
        for _ in 0..8 {
            let q = (da * da + dn * dn) / (h * h);
            let (r, dr) = self.ratio(q);
            let g = r * da - rhs;
            let dg = r + dr * 2.0 * da * da / (h * h);
            if dg.is_nan() || dg <= 0.0 {
                return None;
            }
            let step = g / dg;
            da -= step;
            if step.abs() < 1e-12 {
                break;
            }
        }
        da.is_finite().then_some(along - da)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::target::{Pitch, Target};

    #[test]
    fn small_angle_limit_is_the_thesis_phase() {
        let t = Target::default_thesis();
        let g = t.grating(Axis::X, Pitch::Fine).unwrap();
        let m = StripPhase::new(g, &t.stack);
        // Camera straight above the strip start: rho small, phase = psi.
        let h = 0.5;
        let c = Vector3::new(g.start, g.band_centre(), h);
        assert!((m.start_phase(&c) - g.phase_offset).abs() < 1e-12);
        // 1 mm along: 2 pi d / (k L h) per metre, to first order.
        let p1 = m.phase(&c, g.start + 1e-3, g.band_centre());
        let small = 2.0 * PI * t.stack.separation * 1e-3 / (g.k * g.wavelength * h);
        assert!((p1 - small).abs() < 1e-6 * small, "{p1} vs {small}");
        assert!(
            (m.period_on_target(h) - g.k * g.wavelength * h / t.stack.separation).abs() < 1e-15
        );
    }

    #[test]
    fn exact_ratio_is_the_stacks_displacement() {
        let t = Target::default_thesis();
        let g = t.grating(Axis::Y, Pitch::Coarse).unwrap();
        let m = StripPhase::new(g, &t.stack);
        // The file's k is the stack's nominal k to 4 digits: R matches D / tan a closely.
        for &ta in &[0.0f64, 0.2, 0.6] {
            let (r, _) = m.ratio(ta * ta);
            let want = t.stack.displacement_ratio(ta);
            assert!((r - want).abs() < 1e-4 * want, "{ta}: {r} vs {want}");
        }
        // And the derivative is the derivative.
        let (r1, d1) = m.ratio(0.3);
        let (r2, _) = m.ratio(0.3 + 1e-6);
        assert!(((r2 - r1) / 1e-6 - d1).abs() < 1e-6 * d1.abs().max(1e-9) + 1e-9);
    }

    #[test]
    fn solve_inverts_phase_at_large_angles() {
        let t = Target::default_thesis();
        for g in &t.gratings {
            let m = StripPhase::new(g, &t.stack);
            for c in [
                Vector3::new(0.10, 0.14, 0.30),
                Vector3::new(-0.15, 0.40, 0.35),
                Vector3::new(0.30, -0.1, 0.9),
            ] {
                let (along, across) = (g.start + 0.03, g.band[0]);
                let phi = m.phase(&c, along, across);
                let (ca, cn) = m.coords(c.xy());
                let got = m.solve_camera_along(phi, along, across, cn, c.z).unwrap();
                assert!((got - ca).abs() < 1e-10, "{}: {got} vs {ca}", g.name);
            }
        }
    }
}
