//! The floor the target stands on: a checker of small tiles under a slowly varying
//! shade (value noise), so the light and fringe stages see clutter with edges at
//! all orientations, as on the reference renders.
//!
//! The tile pattern is evaluated per sample (its edges must alias like a sensor's);
//! the shade varies over decimetres and is evaluated once per pixel.

use super::optics::floor_fast;

/// Tile size, metres (the reference floor's tiles are about 2 cm).
pub const TILE: f32 = 0.021;
/// Shade lattice spacings, metres (two octaves).
const SHADE_COARSE: f32 = 0.16;
const SHADE_FINE: f32 = 0.055;

/// Side of the (wrapping) table of shade lattice values: the shade repeats every
/// `LATTICE * SHADE_COARSE` = 41 m, far beyond any view.
const LATTICE: usize = 256;

/// Floor colours in linear light (after exposure), and the shade's lattice values.
#[derive(Debug, Clone)]
pub struct FloorTexture {
    light: [f32; 3],
    dark: [f32; 3],
    /// Two octaves of `LATTICE x LATTICE` values in [0, 1], hashed once up front
    /// (looking them up is cheaper than hashing per pixel).
    lattice: Vec<f32>,
}

impl Default for FloorTexture {
    fn default() -> Self {
        let lattice = [0x51ed_u32, 0x2c1b]
            .iter()
            .flat_map(|&salt| {
                (0..LATTICE * LATTICE)
                    .map(move |k| hash01((k % LATTICE) as i32, (k / LATTICE) as i32, salt))
            })
            .collect();
        // Light tiles about 97/91/84 and dark ones about 74/69/64 in 8-bit output at
        // full shade (warm grey): over a whole view the floor then averages
        // 74/69/64, as on the reference renders.
        FloorTexture {
            light: [0.1265, 0.1085, 0.0915],
            dark: [0.070, 0.061, 0.052],
            lattice,
        }
    }
}

impl FloorTexture {
    /// The tile a floor point lies on.
    #[inline]
    pub fn tile_index(p: [f32; 2]) -> (i32, i32) {
        (
            floor_fast(p[0] * (1.0 / TILE)) as i32,
            floor_fast(p[1] * (1.0 / TILE)) as i32,
        )
    }

    /// The colour of a tile.
    #[inline]
    pub fn tile_colour(&self, (i, j): (i32, i32)) -> [f32; 3] {
        if (i ^ j) & 1 == 0 {
            self.light
        } else {
            self.dark
        }
    }

    /// The tile colour at floor point `p` (per sample).
    #[inline]
    pub fn tile(&self, p: [f32; 2]) -> [f32; 3] {
        self.tile_colour(Self::tile_index(p))
    }

    /// The slowly varying shade at floor point `p`, in [0.2, 1.2] (per pixel).
    pub fn shade(&self, p: [f32; 2]) -> f32 {
        if !(p[0].is_finite() && p[1].is_finite()) || p[0].abs() > 1e6 || p[1].abs() > 1e6 {
            return 1.0;
        }
        let (coarse, fine) = self.lattice.split_at(LATTICE * LATTICE);
        let a = value_noise(
            p[0] * (1.0 / SHADE_COARSE),
            p[1] * (1.0 / SHADE_COARSE),
            coarse,
        );
        let b = value_noise(p[0] * (1.0 / SHADE_FINE), p[1] * (1.0 / SHADE_FINE), fine);
        // Stretched: value noise bunches around one half; the reference floor's shade
        // spans about 1:6 from its darkest patches to its brightest.
        let n = (0.5 + 1.3 * (0.7 * a + 0.3 * b - 0.5)).clamp(0.0, 1.0);
        0.2 + 1.0 * n
    }
}

/// Smooth value noise in [0, 1] on the unit lattice (`table`: wrapping node values).
#[inline]
fn value_noise(x: f32, y: f32, table: &[f32]) -> f32 {
    let (xf, yf) = (floor_fast(x), floor_fast(y));
    let (i, j) = (xf as i32 as usize, yf as i32 as usize);
    let (fx, fy) = (x - xf, y - yf);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let m = LATTICE - 1;
    let v = |di: usize, dj: usize| {
        table[((j.wrapping_add(dj)) & m) * LATTICE + ((i.wrapping_add(di)) & m)]
    };
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * sx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * sx;
    top + (bottom - top) * sy
}

/// A fixed pseudo-random value in [0, 1] per lattice node (integer hash).
fn hash01(i: i32, j: i32, salt: u32) -> f32 {
    let mut h = (i as u32).wrapping_mul(0x8da6_b343) ^ (j as u32).wrapping_mul(0xd816_3841) ^ salt;
    h ^= h >> 13;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 16;
    (h & 0xffff) as f32 / 65535.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_alternate_and_shade_is_bounded() {
        let f = FloorTexture::default();
        let a = f.tile([0.5 * TILE, 0.5 * TILE]);
        let b = f.tile([1.5 * TILE, 0.5 * TILE]);
        assert_ne!(a, b);
        assert_eq!(a, f.tile([1.5 * TILE, 1.5 * TILE]));
        for k in 0..1000 {
            let p = [k as f32 * 0.013 - 5.0, k as f32 * 0.007 - 3.0];
            let s = f.shade(p);
            assert!((0.2..=1.2).contains(&s), "{s}");
        }
        assert_eq!(f.shade([f32::NAN, 0.0]), 1.0);
    }
}
