//! Exposure gains: how bright the frame is, row by row, apart from the scene.
//!
//! A real landing camera's brightness changes under the estimator: auto-exposure
//! steps, mains flicker banding through a rolling shutter, a back light that dims.
//! All are gains in linear light, applied where the scene's colours are made, before
//! the lens blur, gamma and noise ([`super::post`]), as the sensor collects light
//! before it is read. There are two per row because the light has two sources:
//! - `ambient`: the room's light reflected by the floor, the enclosure and the ink;
//! - `emitted`: what the target emits itself (back light through the rulings, the
//!   red lights' discs and halos).
//!
//! What the gains are (auto-exposure level, flicker over a row's exposure window,
//! dimming) is the scenario's business (`scenario::exposure`); here they are only
//! applied: each row is traced in its own copy of the scene whose colour constants
//! carry the row's gains ([`Scene::set_gains`]). The copies are made on the first
//! frame with gains (they share the geometry and the floor texture) and updated in
//! place after, so a frame still allocates nothing. Without gains the renderer uses
//! its scene as before: bytes identical to a render without this module.

use super::scene::Scene;

/// Largest gain accepted; a value beyond it (or not finite) is clipped, so no input
/// makes a pixel's linear value overflow into infinities and NaN.
pub const MAX_GAIN: f32 = 100.0;

/// The gains of one row, linear light (1 is the scene as rendered without them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowGain {
    /// On the room-lit surfaces: floor, enclosure, ink.
    pub ambient: f32,
    /// On the target's own light: the back light and the red lights.
    pub emitted: f32,
}

impl RowGain {
    pub const UNIT: RowGain = RowGain {
        ambient: 1.0,
        emitted: 1.0,
    };

    /// Both gains finite and in 0 ..= [`MAX_GAIN`] (NaN reads as 0).
    pub fn sanitised(self) -> RowGain {
        let clip = |g: f32| {
            if g.is_nan() {
                0.0
            } else {
                g.clamp(0.0, MAX_GAIN)
            }
        };
        RowGain {
            ambient: clip(self.ambient),
            emitted: clip(self.emitted),
        }
    }
}

/// The renderer's per-row scenes for the frames being rendered with gains.
#[derive(Debug, Default)]
pub struct Lighting {
    scenes: Vec<Scene>,
    active: bool,
}

impl Lighting {
    /// Sets the gains of the next frames: `gains(row)` for each of `height` rows, or
    /// none (the scene as it is).
    pub fn set(&mut self, base: &Scene, height: usize, gains: Option<&dyn Fn(usize) -> RowGain>) {
        let Some(gains) = gains else {
            self.active = false;
            return;
        };
        if self.scenes.len() != height {
            self.scenes = vec![base.clone(); height];
        }
        for (row, scene) in self.scenes.iter_mut().enumerate() {
            let g = gains(row).sanitised();
            scene.set_gains(base, g.ambient, g.emitted);
        }
        self.active = true;
    }

    /// The scene row `row` is traced in: its own with gains set, else `base`.
    #[inline]
    pub fn scene<'a>(&'a self, base: &'a Scene, row: usize) -> &'a Scene {
        if self.active {
            self.scenes.get(row).unwrap_or(base)
        } else {
            base
        }
    }

    /// True when the next frames carry gains.
    pub fn is_active(&self) -> bool {
        self.active
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::Appearance;
    use estimator::Target;

    #[test]
    fn gains_scale_ambient_and_emitted_parts_apart() {
        let t = Target::default_thesis();
        let base = Scene::new(&t, Appearance::default());
        let mut l = Lighting::default();
        assert!(std::ptr::eq(l.scene(&base, 3), &base));
        let g = |row: usize| RowGain {
            ambient: 0.5 + row as f32,
            emitted: 0.25,
        };
        l.set(&base, 4, Some(&g));
        let s = l.scene(&base, 1);
        let (a, b) = (s.look.body, base.look.body);
        assert!((a[0] - 1.5 * b[0]).abs() < 1e-7);
        let (a, b) = (s.strip_colour(1.0), base.strip_colour(1.0));
        let want = 1.5 * base.look.ink[0] + 0.25 * (b[0] - base.look.ink[0]);
        assert!((a[0] - want).abs() < 1e-6, "{a:?} {want}");
        assert!((s.look.light[0] - 0.25 * base.look.light[0]).abs() < 1e-7);
        // Out-of-range rows fall back to the scene; garbage gains are clipped.
        assert!(std::ptr::eq(l.scene(&base, 9), &base));
        let bad = RowGain {
            ambient: f32::NAN,
            emitted: f32::INFINITY,
        }
        .sanitised();
        assert_eq!((bad.ambient, bad.emitted), (0.0, MAX_GAIN));
        l.set(&base, 4, None);
        assert!(!l.is_active());
    }
}
