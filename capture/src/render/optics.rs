//! The two-layer grating optics: exact refraction through the stack and the
//! product of the two Ronchi rulings.
//!
//! A ray that meets the top printed layer (Z = 0) at a point p with horizontal
//! tangent g = (dx, dy) / |dz| (the horizontal run per unit drop) crosses the
//! acrylic sheet t at the refracted angle b (sin b = sin a / n), the air gap
//! d - 2t at its own angle a, and the second sheet t at b again, so it reaches the
//! bottom layer (Z = -d) at p + g * (2t tan(b) / tan(a) + (d - 2t)).
//! With q = tan^2 a = |g|^2, tan(b) / tan(a) = 1 / sqrt(n^2 (1 + q) - q): one square
//! root per sample, no trigonometry. This is Snell's law exactly, not the thesis's
//! small-angle k (which the estimator, not the renderer, is allowed to assume).

use estimator::target::{Axis, Grating, Stack};

/// floor(x) without a libm call (the default x86-64 target has no SSE4.1 `roundss`).
/// Exact for |x| < 2^31; larger values saturate, which only ever means a wrong
/// tile or line far beyond any visible detail.
#[inline(always)]
pub fn floor_fast(x: f32) -> f32 {
    let t = (x as i32) as f32;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// The layer stack in the form the per-sample code wants.
#[derive(Debug, Clone, Copy)]
pub struct StackOptics {
    two_t: f32,
    n2: f32,
    gap: f32,
}

impl StackOptics {
    pub fn new(stack: &Stack) -> StackOptics {
        let (d, t, n) = (
            stack.separation,
            stack.acrylic_thickness,
            stack.acrylic_index,
        );
        StackOptics {
            two_t: (2.0 * t) as f32,
            n2: (n * n) as f32,
            gap: (d - 2.0 * t) as f32,
        }
    }

    /// Horizontal displacement to the bottom layer per unit of tangent, D / tan(a),
    /// for q = tan^2(a).
    #[inline]
    pub fn displacement_ratio(&self, q: f32) -> f32 {
        self.two_t / (self.n2 * (1.0 + q) - q).sqrt() + self.gap
    }

    /// Where the ray through top-layer point `p` with tangent `g` meets the bottom layer.
    #[inline]
    pub fn bottom_point(&self, p: [f32; 2], g: [f32; 2]) -> [f32; 2] {
        let r = self.displacement_ratio(g[0] * g[0] + g[1] * g[1]);
        [p[0] + g[0] * r, p[1] + g[1] * r]
    }
}

/// One grating strip, bounds and rulings, in `f32` target coordinates.
#[derive(Debug, Clone, Copy)]
pub struct StripOptics {
    /// Bounds on the top layer: [x0, y0, x1, y1].
    pub rect: [f32; 4],
    along_x: bool,
    start: f32,
    inv_wavelength: f32,
    /// psi / (2 pi): the bottom ruling's shift in periods.
    offset_periods: f32,
}

impl StripOptics {
    pub fn new(g: &Grating) -> StripOptics {
        let (a0, a1) = (g.start as f32, g.end as f32);
        let (b0, b1) = (g.band[0] as f32, g.band[1] as f32);
        let rect = match g.axis {
            Axis::X => [a0, b0, a1, b1],
            Axis::Y => [b0, a0, b1, a1],
        };
        StripOptics {
            rect,
            along_x: g.axis == Axis::X,
            start: g.start as f32,
            inv_wavelength: (1.0 / g.wavelength) as f32,
            offset_periods: (g.phase_offset / std::f64::consts::TAU) as f32,
        }
    }

    #[inline]
    pub fn contains(&self, p: [f32; 2]) -> bool {
        p[0] >= self.rect[0] && p[0] < self.rect[2] && p[1] >= self.rect[1] && p[1] < self.rect[3]
    }

    #[inline]
    fn along(&self, p: [f32; 2]) -> f32 {
        if self.along_x {
            p[0]
        } else {
            p[1]
        }
    }

    /// The top ruling: clear where cos(2 pi (s - start) / L) >= 0, i.e. where the
    /// phase in periods, shifted a quarter, has a fractional part below one half.
    #[inline]
    pub fn top_clear(&self, p: [f32; 2]) -> bool {
        let x = (self.along(p) - self.start) * self.inv_wavelength + 0.25;
        x - floor_fast(x) < 0.5
    }

    /// The bottom ruling, clear where cos(2 pi (s' - start) / L + psi) >= 0. It is
    /// not bounded by the strip: oblique rays see the bottom print beyond the top
    /// strip's outline, as the reference renders show.
    #[inline]
    pub fn bottom_clear(&self, p: [f32; 2]) -> bool {
        let x = (self.along(p) - self.start) * self.inv_wavelength + self.offset_periods + 0.25;
        x - floor_fast(x) < 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estimator::Target;

    #[test]
    fn fast_floor_is_floor() {
        for &x in &[-2.5f32, -2.0, -0.1, 0.0, 0.3, 1.0, 7.9, 123456.7, -98765.4] {
            assert_eq!(floor_fast(x), x.floor(), "{x}");
        }
    }

    #[test]
    fn displacement_matches_the_exact_formula() {
        let stack = Target::default_thesis().stack;
        let o = StackOptics::new(&stack);
        for &ta in &[0.0f64, 0.1, 0.4, 0.9] {
            let got = ta as f32 * o.displacement_ratio((ta * ta) as f32);
            assert!((got as f64 - stack.displacement(ta)).abs() < 1e-7, "{ta}");
        }
    }

    #[test]
    fn rulings_follow_the_cosine_convention() {
        let t = Target::default_thesis();
        let g = &t.gratings[0];
        let s = StripOptics::new(g);
        let l = g.wavelength;
        let at = |x: f64| [x as f32, g.band_centre() as f32];
        // cos >= 0 on [-L/4, L/4] around start + k L, opaque around start + L/2.
        assert!(s.top_clear(at(g.start + 0.2 * l)));
        assert!(s.top_clear(at(g.start + 10.0 * l - 0.2 * l)));
        assert!(!s.top_clear(at(g.start + 0.4 * l)));
        assert!(!s.top_clear(at(g.start + 0.6 * l)));
        // psi = pi flips the bottom ruling.
        let mut flipped = g.clone();
        flipped.phase_offset = std::f64::consts::PI;
        let f = StripOptics::new(&flipped);
        assert!(s.bottom_clear(at(g.start + 0.1 * l)) && !f.bottom_clear(at(g.start + 0.1 * l)));
    }
}
