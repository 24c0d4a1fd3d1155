//! The sensor after the optics: lens blur, gamma, noise, 8-bit quantisation.
//!
//! Blur is a separable Gaussian on linear light (a lens spreads light, not code
//! values), sampled at whole pixels and applied to the pixel values, after the
//! sample average. Where it acts matters for the fine rulings, which image at 0.7 to
//! 1.6 cycles/px: a blur before sampling would erase them, one on pixel values only
//! sees their aliases. The reference renders show the second: the contrast a ruling
//! keeps repeats with period 1 cycle/px (a 0.86 cycles/px ruling keeps what a 0.14
//! one does), and the ratio of theirs to ours over 0.15 to 1.6 cycles/px fits a 4 x 4
//! sample average followed by a pixel-rate Gaussian of 0.548 px to 1 % rms (a 3 x 3,
//! 8 x 8 or exact box average fits 3 to 6 times worse). A sensor whose demosaicing
//! filter acts on pixel values behaves the same way. `tests/render_agreement.rs`
//! re-measures this on every run.
//!
//! Gamma is a lookup table (2.2 by default, as measured on the reference
//! renders: the back-light's 1 : 0.95 : 0.85 shows as 236 : 231 : 220). Noise is
//! added in output levels (the references show the same spread, 2.92 levels, on
//! dark ink and grey enclosure, and clip at 255 in the saturated red), Gaussian, partly
//! shared by a pixel's three channels (correlation 0.26 on the references, as a
//! demosaicing sensor gives; independent channels would make R + G + B, what the
//! fringe stage reads, 20 % less noisy than theirs), from a table of normal draws
//! indexed by a fast generator (a quarter of a `u64` per value).

use rand::rngs::SmallRng;
use rand::{Rng, RngCore, SeedableRng};
use rand_distr::StandardNormal;
use std::sync::OnceLock;

/// Entries of the gamma table over linear [0, 1].
const LUT_SIZE: usize = 65536;

/// A normalised 1-D Gaussian kernel of standard deviation `sigma` pixels.
pub fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 1e-3 {
        return vec![1.0];
    }
    let radius = ((3.0 * sigma).ceil() as usize).clamp(1, 16);
    let w: Vec<f64> = (0..=2 * radius)
        .map(|i| {
            let x = i as f64 - radius as f64;
            (-0.5 * x * x / (sigma * sigma)).exp()
        })
        .collect();
    let sum: f64 = w.iter().sum();
    w.iter().map(|v| (v / sum) as f32).collect()
}

/// Horizontal pass over one row of interleaved RGB (edges clamp).
pub fn blur_row(src: &[f32], dst: &mut [f32], kernel: &[f32]) {
    let width = src.len() / 3;
    let radius = kernel.len() / 2;
    if radius == 0 || width <= 2 * radius {
        dst.copy_from_slice(src);
        return;
    }
    let clamped = |x: usize, dst: &mut [f32]| {
        let mut acc = [0.0f32; 3];
        for (k, &w) in kernel.iter().enumerate() {
            let i = 3 * (x + k).saturating_sub(radius).min(width - 1);
            for c in 0..3 {
                acc[c] += w * src[i + c];
            }
        }
        dst[3 * x..3 * x + 3].copy_from_slice(&acc);
    };
    for x in (0..radius).chain(width - radius..width) {
        clamped(x, dst);
    }
    // Interior: every tap in range, one contiguous window per output value.
    let span = 3 * (kernel.len() - 1) + 1;
    for (i, d) in dst[3 * radius..3 * (width - radius)].iter_mut().enumerate() {
        let window = &src[i..i + span];
        let mut acc = 0.0f32;
        for (k, &w) in kernel.iter().enumerate() {
            acc += w * window[3 * k];
        }
        *d = acc;
    }
}

/// Linear light to output levels (0 ..= 255, before noise and rounding).
#[derive(Debug, Clone)]
pub struct GammaLut {
    levels: Vec<f32>,
}

impl GammaLut {
    pub fn new(gamma: f64) -> GammaLut {
        let levels = (0..LUT_SIZE)
            .map(|i| {
                let lin = i as f64 / (LUT_SIZE - 1) as f64;
                (255.0 * lin.powf(1.0 / gamma)) as f32
            })
            .collect();
        GammaLut { levels }
    }

    /// Output level of a linear value (clipped to [0, 1]; NaN reads as black). The
    /// nearest of 65536 entries: at most 0.02 levels off, even in the darkest ink.
    #[inline]
    pub fn level(&self, lin: f32) -> f32 {
        // `as` saturates (NaN to 0); `min` keeps the index in the table.
        let i = ((lin * (LUT_SIZE - 1) as f32 + 0.5) as usize).min(LUT_SIZE - 1);
        self.levels[i]
    }
}

/// Sensor noise for one row: a generator seeded from the frame seed and the row.
///
/// Values come from a fixed table of 65536 standard-normal draws, indexed by 16-bit
/// slices of the generator's output: Gaussian to the table's resolution, and four
/// values per `u64` drawn.
pub struct RowNoise {
    rng: SmallRng,
    table: &'static [f32],
    sigma: f32,
    bits: u64,
    left: u32,
}

fn normal_table() -> &'static [f32] {
    static TABLE: OnceLock<Vec<f32>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut rng = rand::rngs::StdRng::seed_from_u64(0x6e6f_6973_6500);
        (0..65536)
            .map(|_| rng.sample::<f32, _>(StandardNormal))
            .collect()
    })
}

impl RowNoise {
    pub fn new(frame_seed: u64, row: usize, sigma: f32) -> RowNoise {
        let seed = frame_seed ^ (row as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        RowNoise {
            rng: SmallRng::seed_from_u64(seed),
            table: normal_table(),
            sigma,
            bits: 0,
            left: 0,
        }
    }

    /// A Gaussian value of the configured standard deviation.
    #[inline]
    pub fn gaussian(&mut self) -> f32 {
        if self.left == 0 {
            self.bits = self.rng.next_u64();
            self.left = 4;
        }
        let i = (self.bits & 0xffff) as usize;
        self.bits >>= 16;
        self.left -= 1;
        self.table[i] * self.sigma
    }

    /// A uniform value in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        (self.rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
}

/// Vertical pass for output row `v`: `src` is the whole horizontally blurred image
/// (`stride` floats a row, `height` rows; edges clamp).
pub fn blur_column_row(
    src: &[f32],
    stride: usize,
    height: usize,
    v: usize,
    kernel: &[f32],
    dst: &mut [f32],
) {
    let radius = kernel.len() / 2;
    dst.fill(0.0);
    for (k, &w) in kernel.iter().enumerate() {
        let row = (v + k).saturating_sub(radius).min(height - 1);
        let s = &src[row * stride..(row + 1) * stride];
        for (d, x) in dst.iter_mut().zip(s) {
            *d += w * x;
        }
    }
}

/// How a pixel's noise splits into a part its three channels share and a part each
/// has alone, for a total spread `sigma` and a channel correlation `rho`:
/// shared^2 = rho sigma^2, own^2 = (1 - rho) sigma^2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelNoise {
    pub shared: f32,
    pub own: f32,
}

impl PixelNoise {
    pub fn new(sigma: f32, rho: f32) -> PixelNoise {
        let rho = rho.clamp(0.0, 1.0);
        PixelNoise {
            shared: sigma * rho.sqrt(),
            own: sigma * (1.0 - rho).sqrt(),
        }
    }
}

/// Colour gains (a tint fault), gamma, noise and rounding for one output row;
/// `draws` gives unit normal values.
pub fn finish_row(
    lin: &[f32],
    gain: [f32; 3],
    lut: &GammaLut,
    noise: PixelNoise,
    draws: &mut RowNoise,
    out: &mut [u8],
) {
    for (px, o) in lin.chunks_exact(3).zip(out.chunks_exact_mut(3)) {
        let common = noise.shared * draws.gaussian();
        for c in 0..3 {
            let v = lut.level(px[c] * gain[c]) + common + noise.own * draws.gaussian();
            // Round half up and clip; `as` saturates, NaN gives 0.
            o[c] = (v + 0.5).clamp(0.0, 255.0) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_is_normalised_and_symmetric() {
        let k = gaussian_kernel(0.6);
        let sum: f32 = k.iter().sum();
        assert!((sum - 1.0).abs() < 1e-6);
        assert_eq!(k.len() % 2, 1);
        assert!((k[0] - k[k.len() - 1]).abs() < 1e-9);
        assert_eq!(gaussian_kernel(0.0), vec![1.0]);
    }

    #[test]
    fn gamma_table_matches_the_power_law() {
        let lut = GammaLut::new(2.2);
        for &lin in &[0.0f32, 0.01, 0.0905, 0.5, 1.0, 3.0] {
            let want = 255.0 * (lin.min(1.0) as f64).powf(1.0 / 2.2);
            assert!((lut.level(lin) as f64 - want).abs() < 0.2, "{lin}");
        }
        assert_eq!(lut.level(f32::NAN), 0.0);
    }

    #[test]
    fn channel_noise_has_the_requested_spread_and_correlation() {
        let noise = PixelNoise::new(3.0, 0.26);
        let lut = GammaLut::new(1.0);
        let lin = vec![0.5f32; 3 * 20000];
        let mut out = vec![0u8; lin.len()];
        let mut draws = RowNoise::new(11, 0, 1.0);
        finish_row(&lin, [1.0; 3], &lut, noise, &mut draws, &mut out);
        let v: Vec<[f64; 3]> = out
            .chunks_exact(3)
            .map(|p| [0, 1, 2].map(|c| p[c] as f64 - 127.5))
            .collect();
        let m = |a: usize, b: usize| v.iter().map(|p| p[a] * p[b]).sum::<f64>() / v.len() as f64;
        for c in 0..3 {
            // 3^2 plus the rounding's 1/12.
            assert!((m(c, c).sqrt() - 3.014).abs() < 0.08, "{}", m(c, c).sqrt());
        }
        let rho = m(0, 1) / (m(0, 0) * m(1, 1)).sqrt();
        assert!((rho - 0.26).abs() < 0.03, "{rho}");
    }

    #[test]
    fn noise_has_the_requested_spread() {
        let mut n = RowNoise::new(7, 3, 2.5);
        let v: Vec<f32> = (0..20000).map(|_| n.gaussian()).collect();
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / v.len() as f32).sqrt();
        assert!(mean.abs() < 0.1 && (sd - 2.5).abs() < 0.1, "{mean} {sd}");
    }
}
