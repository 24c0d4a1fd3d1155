//! What a ray sees: the target's top (enclosure, red lights, grating strips) at
//! Z = 0, the floor at Z = -body.height. All colours are linear light after
//! exposure (1.0 is the sensor's white); gamma and noise come later (post.rs).
//!
//! The appearance constants were measured on the reference renders of
//! `shared/samples` (flat patches of enclosure, ink, fully open rulings, the red
//! lights' radial profile), converted to linear light with gamma 2.2.

use super::floor::FloorTexture;
use super::optics::{StackOptics, StripOptics};
use estimator::Target;
use std::sync::Arc;

/// Linear-light colours and the lights' look.
#[derive(Debug, Clone, Copy)]
pub struct Appearance {
    /// The opaque enclosure top (8-bit output 85.3/85.3/89.1: dark blue-grey).
    pub body: [f32; 3],
    /// The rulings' opaque ink seen from above (about 30/30/28).
    pub ink: [f32; 3],
    /// Back-light brightness through two open rulings, times the file's backlight_rgb
    /// (about 234 in red through fully open rulings: the strips' mean and fringe
    /// amplitude, in linear light, as on the reference renders).
    pub backlight_gain: f32,
    /// A light's disc: over-exposed red (the sensor clips it to 255; green and blue
    /// show as 72/63), twice the sensor's white, which keeps the blurred rim as bright
    /// as on the reference renders a tenth of a radius beyond the disc (within a level
    /// at 1.1 to 1.2 radii; 1.74 or 2.1 misses by 3 levels).
    pub light: [f32; 3],
    /// The halo's colour at full coverage (at the disc's rim): dimmer than the disc
    /// (0.57 of its red) and a deeper red. The reference halos hide the enclosure's
    /// green and blue in the fixed ratio this colour gives (-0.045 and -0.062 per unit
    /// of red gained, at every radius from 1.2 to 2.5 radii), and their mean radial
    /// profile matches ours within 1.2 levels on both sample sets.
    pub glow: [f32; 3],
    /// Halo: coverage falls as exp(-(r - R) / (decay R)) outside the disc of radius R ...
    pub glow_decay: f32,
    /// ... and is gone at `glow_extent` R.
    pub glow_extent: f32,
    /// What a ray that meets nothing (above the horizon) sees.
    pub sky: [f32; 3],
}

impl Default for Appearance {
    fn default() -> Self {
        Appearance {
            body: [0.0899, 0.0899, 0.0989],
            ink: [0.0093, 0.0089, 0.0079],
            backlight_gain: 0.827,
            light: [1.95, 0.0627, 0.0462],
            glow: [1.105, 0.0442, 0.036],
            glow_decay: 0.345,
            glow_extent: 2.65,
            sky: [0.0, 0.0, 0.0],
        }
    }
}

/// A red light in `f32`: centre, radius, glow radius, 1 / decay length.
#[derive(Debug, Clone, Copy)]
struct Glow {
    centre: [f32; 2],
    radius: f32,
    reach: f32,
    inv_decay: f32,
    taper: f32,
}

impl Glow {
    /// Colour `c` at `p` with this light's disc and halo over it.
    #[inline]
    fn over(&self, c: [f32; 3], p: [f32; 2], look: &Appearance) -> [f32; 3] {
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        let r2 = dx * dx + dy * dy;
        if r2 >= self.reach * self.reach {
            return c;
        }
        if r2 <= self.radius * self.radius {
            return look.light;
        }
        let r = r2.sqrt();
        let taper = ((self.reach - r) * self.taper).min(1.0);
        let w = (-(r - self.radius) * self.inv_decay).exp() * taper;
        let e = &look.glow;
        [0, 1, 2].map(|k| c[k] + (e[k] - c[k]) * w)
    }
}

/// A red object lying on the floor (the `redblob` fault): centre, radius, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RedBlob {
    pub centre: [f32; 2],
    pub radius: f32,
}

/// The scene in the form the per-sample code wants.
#[derive(Debug, Clone)]
pub struct Scene {
    pub look: Appearance,
    /// Enclosure top, [x0, y0, x1, y1].
    pub body: [f32; 4],
    pub strips: Vec<StripOptics>,
    glows: Vec<Glow>,
    /// Bounding squares of the glows, [x0, y0, x1, y1], for the per-pixel fast path.
    pub glow_boxes: Vec<[f32; 4]>,
    stack: StackOptics,
    /// Floor depth below the top layer, metres.
    pub floor_depth: f32,
    /// Shared, so a per-row copy of the scene with its own exposure gains
    /// ([`Scene::set_gains`]) does not copy the 0.5 MB shade lattice.
    floor: Arc<FloorTexture>,
    backlight: [f32; 3],
    /// Gain on the room-lit floor (folded into its shade); 1 unless
    /// [`Scene::set_gains`] says otherwise.
    ambient: f32,
}

impl Scene {
    pub fn new(target: &Target, look: Appearance) -> Scene {
        let b = &target.body;
        let r = target.lights.radius as f32;
        let glows: Vec<Glow> = target
            .light_positions()
            .iter()
            .map(|c| Glow {
                centre: [c.x as f32, c.y as f32],
                radius: r,
                reach: r * look.glow_extent,
                inv_decay: 1.0 / (r * look.glow_decay),
                taper: 1.0 / (0.25 * r),
            })
            .collect();
        let glow_boxes = glows
            .iter()
            .map(|g| {
                [
                    g.centre[0] - g.reach,
                    g.centre[1] - g.reach,
                    g.centre[0] + g.reach,
                    g.centre[1] + g.reach,
                ]
            })
            .collect();
        let bl = target.stack.backlight_rgb;
        Scene {
            look,
            body: [
                b.min[0] as f32,
                b.min[1] as f32,
                b.max[0] as f32,
                b.max[1] as f32,
            ],
            strips: target.gratings.iter().map(StripOptics::new).collect(),
            glows,
            glow_boxes,
            stack: StackOptics::new(&target.stack),
            floor_depth: b.height as f32,
            floor: Arc::new(FloorTexture::default()),
            backlight: [
                bl[0] as f32 * look.backlight_gain,
                bl[1] as f32 * look.backlight_gain,
                bl[2] as f32 * look.backlight_gain,
            ],
            ambient: 1.0,
        }
    }

    /// True when `p` on the top layer lies on the enclosure.
    #[inline]
    pub fn on_body(&self, p: [f32; 2]) -> bool {
        p[0] >= self.body[0] && p[0] < self.body[2] && p[1] >= self.body[1] && p[1] < self.body[3]
    }

    /// The floor's per-pixel shade at the floor point under top-layer point `p`.
    /// It carries the ambient gain: every floor colour is a tile colour times it.
    pub fn floor_shade(&self, p: [f32; 2], g: [f32; 2]) -> f32 {
        self.floor.shade(self.floor_point(p, g)) * self.ambient
    }

    /// Makes this scene `base` seen with exposure gains (linear light): `ambient` on
    /// what the room lights (enclosure, ink, floor, a blob on it, the sky) and
    /// `emitted` on what the target itself emits (the back light through the
    /// rulings, the red lights' discs and halos). Every colour is a sum of one
    /// ambient and one emitted term (a halo blends enclosure and glow linearly), so
    /// scaling the constants scales each pixel exactly as scaling its two parts.
    /// `self` must be a clone of `base` (the geometry is not copied).
    pub fn set_gains(&mut self, base: &Scene, ambient: f32, emitted: f32) {
        let (a, e) = (ambient, emitted);
        let b = &base.look;
        self.look = Appearance {
            body: b.body.map(|c| c * a),
            ink: b.ink.map(|c| c * a),
            sky: b.sky.map(|c| c * a),
            light: b.light.map(|c| c * e),
            glow: b.glow.map(|c| c * e),
            ..*b
        };
        self.backlight = base.backlight.map(|c| c * e);
        self.ambient = base.ambient * a;
    }

    /// The floor texture.
    pub fn floor(&self) -> &FloorTexture {
        &self.floor
    }

    /// Where the ray through top-layer point `p` with tangent `g` meets the floor.
    #[inline]
    pub fn floor_point(&self, p: [f32; 2], g: [f32; 2]) -> [f32; 2] {
        [
            p[0] + g[0] * self.floor_depth,
            p[1] + g[1] * self.floor_depth,
        ]
    }

    /// Colour of the floor along the ray (top-layer crossing `p`, tangent `g`).
    #[inline]
    pub fn floor_sample(
        &self,
        p: [f32; 2],
        g: [f32; 2],
        shade: f32,
        blob: Option<&RedBlob>,
    ) -> [f32; 3] {
        let f = self.floor_point(p, g);
        if let Some(b) = blob {
            let (dx, dy) = (f[0] - b.centre[0], f[1] - b.centre[1]);
            if dx * dx + dy * dy <= b.radius * b.radius {
                // `shade` carries the ambient gain; the blob's own floor on it
                // (0.6) is on the room's shade, so take the gain out and back.
                let a = self.ambient;
                if a == 1.0 {
                    return blob_colour(shade);
                }
                let s = if a > 0.0 { shade / a } else { 0.0 };
                return blob_colour(s).map(|c| c * a);
            }
        }
        let t = self.floor.tile(f);
        [t[0] * shade, t[1] * shade, t[2] * shade]
    }

    /// Colour of the target top along the ray, `p` on the enclosure.
    #[inline]
    pub fn top_sample(&self, p: [f32; 2], g: [f32; 2]) -> [f32; 3] {
        let mut c = self.look.body;
        for s in &self.strips {
            if s.contains(p) {
                c = self.strip_sample(s, p, g);
                break;
            }
        }
        for l in &self.glows {
            c = l.over(c, p, &self.look);
        }
        c
    }

    /// Enclosure with one light's glow over it (a footprint near light `i` only).
    #[inline]
    pub fn glow_sample(&self, i: usize, p: [f32; 2]) -> [f32; 3] {
        self.glows[i].over(self.look.body, p, &self.look)
    }

    /// Through the top ruling, the stack and the bottom ruling to the back-light.
    #[inline]
    fn strip_sample(&self, s: &StripOptics, p: [f32; 2], g: [f32; 2]) -> [f32; 3] {
        self.strip_colour(if self.strip_clear(s, p, g) { 1.0 } else { 0.0 })
    }

    /// True when the ray passes both rulings of strip `s`.
    #[inline]
    pub fn strip_clear(&self, s: &StripOptics, p: [f32; 2], g: [f32; 2]) -> bool {
        // `&`, not `&&`: no branch, so the sample loop vectorises.
        s.top_clear(p) & s.bottom_clear(self.stack.bottom_point(p, g))
    }

    /// A strip's colour when a fraction `clear` of the samples reach the back-light.
    #[inline]
    pub fn strip_colour(&self, clear: f32) -> [f32; 3] {
        let ink = self.look.ink;
        [
            ink[0] + self.backlight[0] * clear,
            ink[1] + self.backlight[1] * clear,
            ink[2] + self.backlight[2] * clear,
        ]
    }
}

/// A red object on the floor: lit like the floor but saturated red, so it competes
/// with the lights in colour, not in brightness.
#[inline]
pub fn blob_colour(shade: f32) -> [f32; 3] {
    let s = shade.max(0.6);
    [0.75 * s, 0.035 * s, 0.03 * s]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lights_glow_and_strips_transmit() {
        let t = Target::default_thesis();
        let s = Scene::new(&t, Appearance::default());
        let g = [0.0, 0.0];
        // At a light's centre: the light's colour.
        let a = t.light_positions()[0];
        assert_eq!(s.top_sample([a.x as f32, a.y as f32], g), s.look.light);
        // Far from lights and strips: the enclosure.
        assert_eq!(s.top_sample([0.1, 0.12], g), s.look.body);
        // Glow decreases monotonically with distance and vanishes at its reach.
        let r = t.lights.radius as f32;
        let red = |d: f32| s.top_sample([a.x as f32 + d, a.y as f32], g)[0];
        assert!(red(1.2 * r) > red(1.6 * r) && red(1.6 * r) > red(2.2 * r));
        assert_eq!(red(2.7 * r), s.look.body[0]);
        // Straight down through a strip, a clear top line is also clear below (psi = 0).
        let x = &t.gratings[0];
        let p = [
            (x.start + 10.0 * x.wavelength) as f32,
            x.band_centre() as f32,
        ];
        assert!(s.top_sample(p, g)[0] > 0.5);
        let p = [
            (x.start + 10.5 * x.wavelength) as f32,
            x.band_centre() as f32,
        ];
        assert_eq!(s.top_sample(p, g), s.look.ink);
    }
}
