//! The picture faults of the thesis's wireless video link, rendered on demand:
//! snow (interference speckle), a colour cast, a red object on the floor that looks
//! like a light to a colour detector, and black frames (no picture).
//!
//! A [`Fault`] carries its parameters; [`Fault::draw`] picks them at random (seeded)
//! for a kind, so a schedule only decides which kind a frame gets.

use super::scene::RedBlob;
use super::trace::View;
use rand::Rng;

/// The `kind` column of truth.csv (one definition, shared with the estimator's records).
pub use estimator::records::FrameKind;

/// One frame's fault with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    None,
    /// A fraction `density` of pixels replaced by random grey, and extra noise of
    /// `sigma` output levels on every pixel.
    Snow {
        density: f32,
        sigma: f32,
    },
    /// Per-channel gains on linear light.
    Tint {
        gain: [f32; 3],
    },
    /// A red disc on the floor.
    RedBlob(RedBlob),
    /// No picture: the receiver's black with a little noise.
    Black,
}

impl Fault {
    pub fn kind(&self) -> FrameKind {
        match self {
            Fault::None => FrameKind::Good,
            Fault::Snow { .. } => FrameKind::Snow,
            Fault::Tint { .. } => FrameKind::Tint,
            Fault::RedBlob(_) => FrameKind::RedBlob,
            Fault::Black => FrameKind::Black,
        }
    }

    /// Random parameters for a fault of `kind`. A red blob is put on the floor where
    /// `view` sees floor (`floor_at` maps a pixel to its floor point, or `None` when
    /// that pixel sees the target or nothing), so it shows in the frame when any floor
    /// does.
    pub fn draw<R: Rng>(
        kind: FrameKind,
        rng: &mut R,
        image: (u32, u32),
        floor_at: impl Fn(f64, f64) -> Option<[f32; 2]>,
    ) -> Fault {
        match kind {
            FrameKind::Good => Fault::None,
            FrameKind::Black => Fault::Black,
            FrameKind::Snow => Fault::Snow {
                density: rng.random_range(0.03..0.25),
                sigma: rng.random_range(8.0..30.0),
            },
            FrameKind::Tint => {
                // A strong cast in a random hue direction: log-gains on a circle.
                let hue: f32 = rng.random_range(0.0..std::f32::consts::TAU);
                let strength: f32 = rng.random_range(0.35..0.8);
                let third = std::f32::consts::TAU / 3.0;
                let gain = [0.0, 1.0, 2.0].map(|k: f32| (strength * (hue - k * third).cos()).exp());
                Fault::Tint { gain }
            }
            FrameKind::RedBlob => {
                let radius = rng.random_range(0.006..0.016);
                let (w, h) = (image.0 as f64, image.1 as f64);
                let mut centre = [0.5, 0.5];
                for _ in 0..64 {
                    let u = rng.random_range(0.08..0.92) * w;
                    let v = rng.random_range(0.08..0.92) * h;
                    if let Some(p) = floor_at(u, v) {
                        centre = p;
                        break;
                    }
                }
                Fault::RedBlob(RedBlob { centre, radius })
            }
        }
    }
}

/// The floor point a view sees at a normalised camera ray, when it sees floor.
pub fn floor_point(view: &View, ray: [f32; 2], body: &[f32; 4], depth: f32) -> Option<[f32; 2]> {
    let r = &view.r;
    let d = [0, 1, 2].map(|i| r[i][0] * ray[0] + r[i][1] * ray[1] + r[i][2]);
    if d[2] > -1e-6 {
        return None;
    }
    let g = [d[0] / -d[2], d[1] / -d[2]];
    let h = view.c[2];
    let p = [view.c[0] + g[0] * h, view.c[1] + g[1] * h];
    // Keep the blob clear of the enclosure's outline (2 cm).
    let m = 0.02;
    if p[0] > body[0] - m && p[0] < body[2] + m && p[1] > body[1] - m && p[1] < body[3] + m {
        return None;
    }
    Some([p[0] + g[0] * depth, p[1] + g[1] * depth])
}

/// Snow on one finished 8-bit row; `noise` carries the snow's own spread.
pub fn snow_row(row: &mut [u8], noise: &mut super::post::RowNoise, density: f32) {
    for px in row.chunks_exact_mut(3) {
        if noise.uniform() < density {
            let v = (64.0 + 191.0 * noise.uniform()) as u8;
            px.fill(v);
        } else {
            for c in px.iter_mut() {
                let v = *c as f32 + noise.gaussian();
                *c = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn kinds_round_trip_and_draws_match_kind() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for k in FrameKind::ALL {
            assert_eq!(k.name().parse::<FrameKind>().unwrap(), k);
            let f = Fault::draw(k, &mut rng, (640, 480), |_, _| Some([1.0, 2.0]));
            assert_eq!(f.kind(), k);
        }
        assert!("blue".parse::<FrameKind>().is_err());
    }

    #[test]
    fn tint_is_a_real_cast() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for _ in 0..50 {
            let Fault::Tint { gain } =
                Fault::draw(FrameKind::Tint, &mut rng, (640, 480), |_, _| None)
            else {
                panic!("not a tint")
            };
            let (lo, hi) = gain
                .iter()
                .fold((f32::MAX, 0.0f32), |(a, b), &g| (a.min(g), b.max(g)));
            assert!(hi / lo > 1.6, "{gain:?}");
        }
    }
}
