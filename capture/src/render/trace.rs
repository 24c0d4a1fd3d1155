//! Casting the sample rays of one image row into the scene.
//!
//! Each sample's camera ray (from the ray table) is turned into the target frame
//! and cut with the top layer: p = c + g * h, g = (dx, dy) / -dz the ray's horizontal
//! run per unit drop, h the camera height. The floor point and the bottom-layer point
//! follow from p and g without another division.
//!
//! Speed comes from not shading what cannot vary. The pixel's four corners (from
//! the ray table, shared with its neighbours and cast once per frame) bound its
//! footprint (the box is grown a little for the lens map's curvature), and:
//! - a footprint on plain enclosure gets the enclosure colour;
//! - a footprint on one floor tile gets that tile's colour (across tile edges, the
//!   floor's samples are interpolated between the exact corner rays: see
//!   [`floor_pixel`]);
//! - a footprint inside one strip only counts the samples that pass both rulings;
//! - anything else (edges, lights, tile corners) shades every sample in full.
//!
//! Every path gives what shading all samples would: the shortcuts only skip work
//! whose result is known.

use super::floor::{FloorTexture, TILE};
use super::optics::floor_fast;
use super::optics::StripOptics;
use super::scene::{RedBlob, Scene};

/// The camera pose in the form the per-sample code wants.
#[derive(Debug, Clone, Copy)]
pub struct View {
    /// Optical centre in T (its height `c[2]` is > 0).
    pub c: [f32; 3],
    /// R_TC, row-major.
    pub r: [[f32; 3]; 3],
}

/// Per-frame extras the faults add to the scene.
#[derive(Debug, Clone, Copy, Default)]
pub struct Extras {
    pub blob: Option<RedBlob>,
}

/// Flushes denormal floats to zero on this thread while alive (x86-64 FTZ and DAZ).
///
/// Why: the compiler packs pairs of `f32` into SSE registers whose unused lanes hold
/// leftovers; when those underflow, every multiply takes a microcode assist (~100
/// cycles), which made the light-glow samples 20x slower. Renders never need
/// denormals. The previous mode is restored on drop (rayon's threads are shared).
pub struct DenormalGuard {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl DenormalGuard {
    #[allow(deprecated)]
    pub fn new() -> DenormalGuard {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            // SAFETY: SSE is part of the x86-64 baseline; FTZ (bit 15) and DAZ (bit 6)
            // only change how this thread rounds tiny floats.
            unsafe {
                let saved = _mm_getcsr();
                _mm_setcsr(saved | 0x8040);
                DenormalGuard { saved }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        DenormalGuard {}
    }
}

impl Default for DenormalGuard {
    fn default() -> Self {
        DenormalGuard::new()
    }
}

impl Drop for DenormalGuard {
    #[allow(deprecated)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the mode read in `new` on the same thread.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved)
        }
    }
}

/// The tangent g of a normalised camera ray (x, y, 1); `None` at or above the horizon.
#[inline(always)]
fn tangent(view: &View, ray: [f32; 2]) -> Option<[f32; 2]> {
    let r = &view.r;
    let dz = r[2][0] * ray[0] + r[2][1] * ray[1] + r[2][2];
    if dz > -1e-6 {
        return None;
    }
    Some(tangent_unchecked(view, ray))
}

/// [`tangent`] for rays known to point below the horizon (inside a footprint whose
/// corners do): branch-free, so the sample loops vectorise.
#[inline(always)]
fn tangent_unchecked(view: &View, ray: [f32; 2]) -> [f32; 2] {
    let r = &view.r;
    let dz = r[2][0] * ray[0] + r[2][1] * ray[1] + r[2][2];
    let inv = -1.0 / dz.min(-1e-6);
    let dx = r[0][0] * ray[0] + r[0][1] * ray[1] + r[0][2];
    let dy = r[1][0] * ray[0] + r[1][1] * ray[1] + r[1][2];
    [dx * inv, dy * inv]
}

/// Top-layer points of one row of pixel corners (NaN where a ray misses).
pub fn corner_row(view: &View, rays: &[[f32; 2]], out: &mut [[f32; 2]]) {
    let h = view.c[2];
    for (ray, p) in rays.iter().zip(out.iter_mut()) {
        *p = match tangent(view, *ray) {
            Some(g) => [view.c[0] + g[0] * h, view.c[1] + g[1] * h],
            None => [f32::NAN, f32::NAN],
        };
    }
}

#[inline]
fn overlaps(a: &[f32; 4], b: &[f32; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

#[inline]
fn inside(a: &[f32; 4], outer: &[f32; 4]) -> bool {
    a[0] >= outer[0] && a[2] < outer[2] && a[1] >= outer[1] && a[3] < outer[3]
}

/// What a pixel's footprint needs.
enum Footprint {
    /// Plain enclosure.
    Body,
    /// Floor only; `Some` when the whole footprint is on one tile.
    Floor(Option<(i32, i32)>),
    /// Inside this strip, clear of lights.
    Strip(usize),
    /// Enclosure near this light only.
    Glow(usize),
    Mixed,
}

fn bounds(points: &[[f32; 2]; 4]) -> [f32; 4] {
    let mut bb = [f32::MAX, f32::MAX, f32::MIN, f32::MIN];
    for p in points {
        bb = [
            bb[0].min(p[0]),
            bb[1].min(p[1]),
            bb[2].max(p[0]),
            bb[3].max(p[1]),
        ];
    }
    // Grow the box a little: the lens map bends the pixel's edges slightly.
    let m = 0.05 * ((bb[2] - bb[0]) + (bb[3] - bb[1])) + 1e-6;
    [bb[0] - m, bb[1] - m, bb[2] + m, bb[3] + m]
}

fn classify(scene: &Scene, view: &View, extras: &Extras, top: &[[f32; 2]; 4]) -> Footprint {
    let bb = bounds(top);
    if !bb.iter().all(|v| v.is_finite()) {
        return Footprint::Mixed;
    }
    if !overlaps(&bb, &scene.body) {
        // Floor point of a top-layer point p: c + (p - c) (h + H) / h.
        let k = (view.c[2] + scene.floor_depth) / view.c[2];
        let floor = top.map(|p| {
            [
                view.c[0] + (p[0] - view.c[0]) * k,
                view.c[1] + (p[1] - view.c[1]) * k,
            ]
        });
        let fb = bounds(&floor);
        if !fb.iter().all(|v| v.is_finite()) {
            return Footprint::Floor(None);
        }
        let blob_near = extras.blob.is_some_and(|b| {
            let r = b.radius;
            overlaps(
                &fb,
                &[
                    b.centre[0] - r,
                    b.centre[1] - r,
                    b.centre[0] + r,
                    b.centre[1] + r,
                ],
            )
        });
        let lo = FloorTexture::tile_index([fb[0], fb[1]]);
        let hi = FloorTexture::tile_index([fb[2], fb[3]]);
        return Footprint::Floor((lo == hi && !blob_near).then_some(lo));
    }
    if !inside(&bb, &scene.body) {
        return Footprint::Mixed;
    }
    let mut glow = None;
    for (i, g) in scene.glow_boxes.iter().enumerate() {
        if overlaps(&bb, g) {
            if glow.is_some() {
                return Footprint::Mixed;
            }
            glow = Some(i);
        }
    }
    let mut hit = None;
    for (i, s) in scene.strips.iter().enumerate() {
        if overlaps(&bb, &s.rect) {
            if hit.is_some() || !inside(&bb, &s.rect) {
                return Footprint::Mixed;
            }
            hit = Some(i);
        }
    }
    match (hit, glow) {
        (Some(i), None) => Footprint::Strip(i),
        (None, Some(i)) => Footprint::Glow(i),
        (None, None) => Footprint::Body,
        (Some(_), Some(_)) => Footprint::Mixed,
    }
}

/// Renders one row into `out` (3 linear `f32` a pixel). `rays` is the row of the ray
/// table (`n2` samples a pixel); `upper` and `lower` are the top-layer points of the
/// pixel corners above and below the row ([`corner_row`]).
#[allow(clippy::too_many_arguments)]
pub fn trace_row(
    scene: &Scene,
    view: &View,
    extras: &Extras,
    rays: &[[f32; 2]],
    n2: usize,
    upper: &[[f32; 2]],
    lower: &[[f32; 2]],
    out: &mut [f32],
) {
    let _ftz = DenormalGuard::new();
    let inv_n2 = 1.0 / n2 as f32;
    let n = (n2 as f32).sqrt().round() as usize;
    // The floor shade varies over centimetres, a pixel's footprint is millimetres:
    // one evaluation serves a pair of pixels.
    let mut shade_cache: Option<(usize, f32)> = None;
    let mut pixel_shade = |u: usize, top: &[[f32; 2]; 4]| match shade_cache {
        Some((at, s)) if at + 1 == u => s,
        _ => {
            let s = pixel_shade(scene, view, top);
            shade_cache = Some((u, s));
            s
        }
    };
    for (u, (px_rays, rgb)) in rays
        .chunks_exact(n2)
        .zip(out.chunks_exact_mut(3))
        .enumerate()
    {
        let top = [upper[u], upper[u + 1], lower[u], lower[u + 1]];
        let c = match classify(scene, view, extras, &top) {
            Footprint::Body => scene.look.body,
            Footprint::Strip(i) => strip_pixel(scene, view, &scene.strips[i], px_rays, inv_n2),
            Footprint::Glow(i) => glow_pixel(scene, view, i, px_rays, inv_n2),
            Footprint::Floor(tile) => {
                let shade = pixel_shade(u, &top);
                match tile {
                    Some(t) => {
                        let c = scene.floor().tile_colour(t);
                        [c[0] * shade, c[1] * shade, c[2] * shade]
                    }
                    None if extras.blob.is_none() => floor_pixel(scene, view, &top, n, shade),
                    None => full_pixel(scene, view, extras, px_rays, shade, true, inv_n2),
                }
            }
            Footprint::Mixed => {
                let shade = pixel_shade(u, &top);
                full_pixel(scene, view, extras, px_rays, shade, false, inv_n2)
            }
        };
        rgb.copy_from_slice(&c);
    }
}

/// The floor's slowly varying shade, once per pixel, under the middle of its corners.
fn pixel_shade(scene: &Scene, view: &View, top: &[[f32; 2]; 4]) -> f32 {
    let p = [
        0.25 * (top[0][0] + top[1][0] + top[2][0] + top[3][0]),
        0.25 * (top[0][1] + top[1][1] + top[2][1] + top[3][1]),
    ];
    let h = view.c[2];
    let g = [(p[0] - view.c[0]) / h, (p[1] - view.c[1]) / h];
    scene.floor_shade(p, g)
}

/// A footprint near one light: its disc and glow over the enclosure.
fn glow_pixel(
    scene: &Scene,
    view: &View,
    light: usize,
    px_rays: &[[f32; 2]],
    inv_n2: f32,
) -> [f32; 3] {
    let h = view.c[2];
    let mut acc = [0.0f32; 3];
    for &ray in px_rays {
        let g = tangent_unchecked(view, ray);
        let c = scene.glow_sample(light, [view.c[0] + g[0] * h, view.c[1] + g[1] * h]);
        acc = [acc[0] + c[0], acc[1] + c[1], acc[2] + c[2]];
    }
    acc.map(|a| a * inv_n2)
}

/// A floor footprint across tile edges: the fraction of samples on light tiles.
///
/// The floor is clutter, not something the estimator measures, so its samples are
/// not cast one by one: they are placed bilinearly between the pixel's four exact
/// corner rays (the lens and perspective maps are affine to well under 0.01 px
/// across one pixel). This keeps the floor, most of a distant view, cheap.
fn floor_pixel(scene: &Scene, view: &View, top: &[[f32; 2]; 4], n: usize, shade: f32) -> [f32; 3] {
    // Corners on the floor, in tile units.
    let k = (view.c[2] + scene.floor_depth) / view.c[2];
    let f = top.map(|p| {
        [
            (view.c[0] + (p[0] - view.c[0]) * k) * (1.0 / TILE),
            (view.c[1] + (p[1] - view.c[1]) * k) * (1.0 / TILE),
        ]
    });
    // Tiles counted from the footprint's lowest one; a footprint under two tiles wide
    // then needs only a comparison per axis and sample.
    let (x0, y0) = (
        floor_fast(f.iter().fold(f32::MAX, |a, p| a.min(p[0]))),
        floor_fast(f.iter().fold(f32::MAX, |a, p| a.min(p[1]))),
    );
    let wide = f.iter().any(|p| p[0] - x0 >= 2.0 || p[1] - y0 >= 2.0);
    let base = (x0 as i32 ^ y0 as i32) & 1;
    let step = 1.0 / n as f32;
    let mut odd = 0u32;
    for j in 0..n {
        let t = (j as f32 + 0.5) * step;
        let left = [
            f[0][0] + (f[2][0] - f[0][0]) * t,
            f[0][1] + (f[2][1] - f[0][1]) * t,
        ];
        let right = [
            f[1][0] + (f[3][0] - f[1][0]) * t,
            f[1][1] + (f[3][1] - f[1][1]) * t,
        ];
        for i in 0..n {
            let s = (i as f32 + 0.5) * step;
            let p = [
                left[0] + (right[0] - left[0]) * s,
                left[1] + (right[1] - left[1]) * s,
            ];
            odd += if wide {
                ((floor_fast(p[0]) as i32 ^ floor_fast(p[1]) as i32) & 1) as u32
            } else {
                ((p[0] - x0 >= 1.0) as i32 ^ (p[1] - y0 >= 1.0) as i32 ^ base) as u32
            };
        }
    }
    let frac = 1.0 - odd as f32 * step * step;
    let (a, b) = (
        scene.floor().tile_colour((0, 0)),
        scene.floor().tile_colour((0, 1)),
    );
    [0, 1, 2].map(|c| (b[c] + (a[c] - b[c]) * frac) * shade)
}

/// A footprint inside one strip: the fraction of samples through both rulings.
fn strip_pixel(
    scene: &Scene,
    view: &View,
    strip: &StripOptics,
    px_rays: &[[f32; 2]],
    inv_n2: f32,
) -> [f32; 3] {
    let h = view.c[2];
    let mut clear = 0u32;
    for &ray in px_rays {
        let g = tangent_unchecked(view, ray);
        let p = [view.c[0] + g[0] * h, view.c[1] + g[1] * h];
        clear += scene.strip_clear(strip, p, g) as u32;
    }
    scene.strip_colour(clear as f32 * inv_n2)
}

/// Every sample shaded in full.
fn full_pixel(
    scene: &Scene,
    view: &View,
    extras: &Extras,
    px_rays: &[[f32; 2]],
    shade: f32,
    floor_only: bool,
    inv_n2: f32,
) -> [f32; 3] {
    let h = view.c[2];
    let blob = extras.blob.as_ref();
    let mut acc = [0.0f32; 3];
    for &ray in px_rays {
        let c = match tangent(view, ray) {
            None => scene.look.sky,
            Some(g) => {
                let p = [view.c[0] + g[0] * h, view.c[1] + g[1] * h];
                if !floor_only && scene.on_body(p) {
                    scene.top_sample(p, g)
                } else if blob.is_none() {
                    let t = scene.floor().tile(scene.floor_point(p, g));
                    [t[0] * shade, t[1] * shade, t[2] * shade]
                } else {
                    scene.floor_sample(p, g, shade, blob)
                }
            }
        };
        acc[0] += c[0];
        acc[1] += c[1];
        acc[2] += c[2];
    }
    [acc[0] * inv_n2, acc[1] * inv_n2, acc[2] * inv_n2]
}
