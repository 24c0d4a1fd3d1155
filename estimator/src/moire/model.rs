//! The exact moire phase model of one grating strip.
//!
//! A pixel sees the top-layer point `q` where its ray meets Z = 0; through the stack the
//! same ray meets the bottom layer displaced by `D(tan a)` along its horizontal
//! direction. Along the strip's axis that displacement is `delta = D * (q - c)_s / rho`,
//! and since `(q - c)` is the ray's horizontal part scaled by `h / |r_z|`,
//! `delta = (D / tan a) * r_s / |r_z|`: it depends on the ray DIRECTION in the target
//! frame only. So the phase a pixel sees, `Phi = 2 pi delta / L + psi`, measures the
//! ray's angle; where that ray lands (which fixes the camera centre) comes from the
//! image geometry (lights, strip outline). No small-angle approximation is made here:
//! `D / tan a` is [`Stack::displacement_ratio`], scaled per strip by the calibrated
//! `k` (`k_nominal / k`, so an uncalibrated file with the nominal `k` is the exact stack).

use crate::target::{Axis, Grating, Pitch, Stack, Target};
use nalgebra::{Vector2, Vector3};
use std::f64::consts::TAU;

/// One strip, with everything the phase model needs precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct StripModel {
    pub name: String,
    pub axis: Axis,
    pub pitch: Pitch,
    /// Ruling wavelength L, m.
    pub wavelength: f64,
    pub start: f64,
    pub end: f64,
    pub band: [f64; 2],
    /// Layer misalignment psi, rad.
    pub phase_offset: f64,
    /// k_nominal / k: the strip's calibrated departure from the stack's exact refraction.
    pub k_scale: f64,
    // Stack constants: D / tan a = two_t * (n^2 (1 + q) - q)^(-1/2) + gap, q = tan^2 a.
    two_t: f64,
    gap: f64,
    n2: f64,
}

impl StripModel {
    pub fn new(g: &Grating, pitch: Pitch, stack: &Stack) -> StripModel {
        StripModel {
            name: g.name.clone(),
            axis: g.axis,
            pitch,
            wavelength: g.wavelength,
            start: g.start,
            end: g.end,
            band: g.band,
            phase_offset: g.phase_offset,
            k_scale: stack.nominal_k() / g.k,
            two_t: 2.0 * stack.acrylic_thickness,
            gap: stack.separation - 2.0 * stack.acrylic_thickness,
            n2: stack.acrylic_index * stack.acrylic_index,
        }
    }

    /// The four strips of a target that the solver uses: fine and coarse, X and Y, in
    /// the order X-coarse, Y-coarse, X-fine, Y-fine (coarse entries may be missing).
    pub fn of_target(target: &Target) -> Vec<StripModel> {
        let mut out = Vec::new();
        for pitch in [Pitch::Coarse, Pitch::Fine] {
            for axis in [Axis::X, Axis::Y] {
                if let Some(g) = target.grating(axis, pitch) {
                    out.push(StripModel::new(g, pitch, &target.stack));
                }
            }
        }
        out
    }

    /// `D / tan a` for `q = tan^2 a`, and its derivative with respect to `q`.
    #[inline]
    fn ratio(&self, q: f64) -> (f64, f64) {
        let m = self.n2 * (1.0 + q) - q;
        let inv = 1.0 / m.sqrt();
        let r = self.two_t * inv + self.gap;
        let dr = -0.5 * self.two_t * (self.n2 - 1.0) * inv / m;
        (self.k_scale * r, self.k_scale * dr)
    }

    /// Phase slope per unit ray tangent at normal incidence, rad (2 pi d / (k L)).
    pub fn phase_per_tangent(&self) -> f64 {
        TAU * self.ratio(0.0).0 / self.wavelength
    }

    /// Moire period on the target at height `h` (small angle), m.
    pub fn period_on_target(&self, h: f64) -> f64 {
        TAU * h / self.phase_per_tangent()
    }

    /// Moire phase seen along a ray (target-frame direction, pointing down: r_z < 0).
    /// Not wrapped. `None` for rays that do not go down towards the target.
    #[inline]
    pub fn phase(&self, r: &Vector3<f64>) -> Option<f64> {
        if !(r.z < -1e-9) {
            return None;
        }
        let w = -r.z;
        let q = (r.x * r.x + r.y * r.y) / (w * w);
        let a = match self.axis {
            Axis::X => r.x,
            Axis::Y => r.y,
        };
        let (g, _) = self.ratio(q);
        Some(TAU / self.wavelength * g * a / w + self.phase_offset)
    }

    /// Phase and its gradient with respect to the ray direction.
    pub fn phase_and_gradient(&self, r: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        if !(r.z < -1e-9) {
            return None;
        }
        let w = -r.z;
        let h2 = r.x * r.x + r.y * r.y;
        let q = h2 / (w * w);
        let (a, e) = match self.axis {
            Axis::X => (r.x, Vector3::x()),
            Axis::Y => (r.y, Vector3::y()),
        };
        let (g, dg) = self.ratio(q);
        let kk = TAU / self.wavelength;
        let big_a = a / w;
        let dq = Vector3::new(
            2.0 * r.x / (w * w),
            2.0 * r.y / (w * w),
            2.0 * h2 / (w * w * w),
        );
        let da = e / w + Vector3::new(0.0, 0.0, a / (w * w));
        let grad = (dq * (dg * big_a) + da * g) * kk;
        Some((kk * g * big_a + self.phase_offset, grad))
    }

    /// (along, across) coordinates of a target point in this strip's frame.
    #[inline]
    pub fn coords(&self, p: Vector2<f64>) -> (f64, f64) {
        self.axis.split(p)
    }

    /// A target point from strip coordinates.
    pub fn point(&self, along: f64, across: f64) -> Vector2<f64> {
        self.axis.join(along, across)
    }

    /// True when the strip coordinates lie inside the strip shrunk by `margin`.
    #[inline]
    pub fn inside(&self, along: f64, across: f64, margin: f64) -> bool {
        along >= self.start + margin
            && along <= self.end - margin
            && across >= self.band[0] + margin
            && across <= self.band[1] - margin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The X-fine strip with exactly the stack's k (the file rounds it to 1.0712).
    fn x_fine() -> StripModel {
        let t = Target::default_thesis();
        let mut g = t.grating(Axis::X, Pitch::Fine).unwrap().clone();
        g.k = t.stack.nominal_k();
        StripModel::new(&g, Pitch::Fine, &t.stack)
    }

    #[test]
    fn phase_is_the_conventions_formula() {
        // Camera at c, top-layer point s: Phi = 2 pi D (s - cx) / (rho L) + psi.
        let t = Target::default_thesis();
        let m = x_fine();
        let c: Vector3<f64> = Vector3::new(0.1, 0.12, 0.45);
        let s: Vector3<f64> = Vector3::new(0.13, 0.245, 0.0);
        let r = s - c;
        let rho = (r.x * r.x + r.y * r.y).sqrt();
        let d = t.stack.displacement(rho / c.z);
        let expect = TAU * d * (s.x - c.x) / rho / m.wavelength;
        assert!((m.phase(&r).unwrap() - expect).abs() < 1e-9);
        // Small angle: 2 pi d (s - cx) / (k L h).
        let s = Vector3::new(0.1001, 0.12, 0.0);
        let small = TAU * t.stack.separation * 1e-4 / (t.stack.nominal_k() * m.wavelength * c.z);
        assert!((m.phase(&(s - c)).unwrap() - small).abs() < 1e-6);
        assert!(m.phase(&Vector3::new(0.0, 0.0, 1.0)).is_none());
    }

    #[test]
    fn gradient_matches_finite_difference() {
        let m = x_fine();
        let r = Vector3::new(0.2, -0.15, -0.9);
        let (p, g) = m.phase_and_gradient(&r).unwrap();
        assert!((p - m.phase(&r).unwrap()).abs() < 1e-12);
        for k in 0..3 {
            let mut dr = Vector3::zeros();
            dr[k] = 1e-7;
            let fd = (m.phase(&(r + dr)).unwrap() - m.phase(&(r - dr)).unwrap()) / 2e-7;
            assert!(
                (fd - g[k]).abs() < 1e-4 * (1.0 + g[k].abs()),
                "{k}: {fd} {}",
                g[k]
            );
        }
    }

    #[test]
    fn fine_period_is_about_17_mm_at_043_m() {
        let p = x_fine().period_on_target(0.43);
        assert!((p - 0.0173).abs() < 0.0005, "{p}");
    }
}
