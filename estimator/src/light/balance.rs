//! The frame's own colour balance, so that "red" means red relative to the frame.
//!
//! A colour cast (a reddish or bluish tint of the whole frame, a white-balance error)
//! moves every pixel; a grey-world balance of the frame itself undoes it before the
//! lights are thresholded, and the lights stay the reddest things in view.

use crate::image::RgbImage;

/// Per-channel white-balance gains of a frame, 8.8 fixed point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Balance {
    pub gains: [u32; 3],
    /// Mean channel value of the frame before balancing, 0..=255.
    pub mean_level: f64,
    /// Brightest minus darkest grid pixel (channel mean), 0..=255: near 0 for a flat frame.
    pub spread: f64,
}

impl Balance {
    /// Grey-world balance from a sparse grid of the frame (every 8th row and column).
    /// Gains are clamped to [1/4, 4] so that a nearly empty channel cannot blow up.
    pub fn of_frame(image: &RgbImage) -> Balance {
        let mut sum = [0u64; 3];
        let mut n = 0u64;
        let (mut lo, mut hi) = (u32::MAX, 0u32);
        for y in (0..image.height()).step_by(8) {
            let row = image.row(y);
            for px in row.chunks_exact(3).step_by(8) {
                sum[0] += px[0] as u64;
                sum[1] += px[1] as u64;
                sum[2] += px[2] as u64;
                let grey = px[0] as u32 + px[1] as u32 + px[2] as u32;
                lo = lo.min(grey);
                hi = hi.max(grey);
                n += 1;
            }
        }
        let n = n.max(1) as f64;
        let mean = sum.map(|s| s as f64 / n);
        let grey = (mean[0] + mean[1] + mean[2]) / 3.0;
        let gain = |m: f64| {
            let g = if m > 0.5 { grey / m } else { 1.0 };
            (g.clamp(0.25, 4.0) * 256.0).round() as u32
        };
        Balance {
            gains: [gain(mean[0]), gain(mean[1]), gain(mean[2])],
            mean_level: grey,
            spread: hi.saturating_sub(lo) as f64 / 3.0,
        }
    }

    /// Balanced redness of a pixel: balanced red minus the larger of balanced green and
    /// blue, in 0..=255-ish units (negative for pixels that are not red).
    #[inline(always)]
    pub fn redness(&self, px: &[u8]) -> i32 {
        let r = px[0] as u32 * self.gains[0];
        let g = px[1] as u32 * self.gains[1];
        let b = px[2] as u32 * self.gains[2];
        (r as i32 - g.max(b) as i32) >> 8
    }
}
