//! Where the camera's chroma sits: the offset of the lights' redness centroids from
//! their luma centroids, learnt over frames and taken off the redness centroids.
//!
//! A subsampled chroma plane (YUYV, MJPG) is placed back on the pixel grid where the
//! decoder believes its samples were taken; an encoder that took them elsewhere (the
//! first pixel of each 2x2 cell instead of its centre, as `jpeg-encoder` does) shifts
//! every redness centroid by the same fraction of a pixel, about (+0.5, +0.5) px. The
//! fringes read luma and do not move, so the lights would disagree with them by a
//! tilt. The luma centroid ([`super::luma`]) has no siting but is noisier, so one
//! frame's five lights only give the offset to about 0.1 px; averaged over frames the
//! offset is known to a hundredth of a pixel after a few dozen.
//!
//! A full-chroma frame (the renders) has no offset: the estimate is then noise, and
//! it is shrunk towards zero unless it stands out of its own uncertainty, so a raw
//! frame keeps its redness centroids as they are.

use nalgebra::Vector2;

/// Lights over which the estimate averages (an exponential memory): 50 frames. A
/// camera's siting does not change; the memory only bounds what one bad stretch costs.
const MEMORY: f64 = 250.0;
/// Floor of the per-light scatter of the difference, pixels (the variance starts at it).
const SCATTER_FLOOR: f64 = 0.02;
/// Differences further than this many scatters from the mean are clipped to it (a
/// light whose luma disc holds a speck or the edge of a strip).
const CLIP: f64 = 3.0;
/// Shrinkage: an axis's offset is applied in full once it stands many times its
/// standard error, not at all below twice it (James-Stein style, per axis).
const SHRINK: f64 = 2.0;

/// The learnt chroma offset (redness centre minus luma centre), pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChromaSiting {
    mean: Vector2<f64>,
    /// Per-axis variance of one light's difference, px^2.
    variance: Vector2<f64>,
    /// Lights seen, capped at [`MEMORY`].
    count: f64,
}

impl Default for ChromaSiting {
    fn default() -> Self {
        ChromaSiting {
            mean: Vector2::zeros(),
            variance: Vector2::repeat(SCATTER_FLOOR * SCATTER_FLOOR),
            count: 0.0,
        }
    }
}

impl ChromaSiting {
    /// Adds one light's redness-minus-luma difference, pixels; non-finite ones are
    /// ignored.
    pub fn add(&mut self, difference: Vector2<f64>) {
        if !(difference.x.is_finite() && difference.y.is_finite()) {
            return;
        }
        let mut d = difference;
        if self.count >= 20.0 {
            for k in 0..2 {
                let s = CLIP * self.variance[k].sqrt();
                d[k] = d[k].clamp(self.mean[k] - s, self.mean[k] + s);
            }
        }
        self.count = (self.count + 1.0).min(MEMORY);
        let gain = 1.0 / self.count;
        let step = d - self.mean;
        self.mean += step * gain;
        let floor = SCATTER_FLOOR * SCATTER_FLOOR;
        for k in 0..2 {
            let v = self.variance[k] + gain * (step[k] * step[k] * (1.0 - gain) - self.variance[k]);
            self.variance[k] = if self.count <= 1.0 {
                floor
            } else {
                v.max(floor)
            };
        }
    }

    /// The offset to take off each redness centroid, pixels: the mean difference,
    /// shrunk on an axis where it does not stand out of its standard error.
    pub fn offset(&self) -> Vector2<f64> {
        if self.count < 1.0 {
            return Vector2::zeros();
        }
        Vector2::from_fn(|k, _| {
            let m = self.mean[k];
            let se2 = self.variance[k] / self.count;
            if m * m <= 0.0 {
                return 0.0;
            }
            m * (1.0 - SHRINK * SHRINK * se2 / (m * m)).max(0.0)
        })
    }

    /// Lights averaged so far (at most the memory).
    pub fn count(&self) -> f64 {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic scatter in [-a, a] (a fixed sequence, no RNG needed).
    fn wobble(i: usize, a: f64) -> f64 {
        a * ((i as f64 * 2.399_963).sin())
    }

    #[test]
    fn learns_a_half_pixel_siting_from_noisy_lights() {
        let mut s = ChromaSiting::default();
        for i in 0..200 {
            s.add(Vector2::new(0.5 + wobble(i, 0.3), 0.5 + wobble(i + 7, 0.3)));
        }
        let o = s.offset();
        assert!((o.x - 0.5).abs() < 0.03 && (o.y - 0.5).abs() < 0.03, "{o}");
    }

    #[test]
    fn leaves_full_chroma_centroids_alone() {
        let mut s = ChromaSiting::default();
        for i in 0..5 {
            s.add(Vector2::new(
                0.003 + wobble(i, 0.06),
                -0.004 + wobble(i + 3, 0.06),
            ));
        }
        assert_eq!(s.offset(), Vector2::zeros());
    }

    #[test]
    fn a_wild_light_moves_a_settled_estimate_little() {
        let mut s = ChromaSiting::default();
        for i in 0..100 {
            s.add(Vector2::new(0.5 + wobble(i, 0.1), 0.5 + wobble(i + 1, 0.1)));
        }
        let before = s.offset();
        s.add(Vector2::new(30.0, -30.0));
        s.add(Vector2::new(f64::NAN, 0.0));
        assert!((s.offset() - before).norm() < 0.01);
    }
}
