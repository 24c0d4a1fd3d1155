//! Whether a frame's chroma is at full resolution, from the frame itself.
//!
//! The lights are measured by their redness, a chroma quantity, which is only as
//! sharp as the camera's chroma: a render has it at every pixel, YUYV at every second
//! column, MJPG (JPEG 4:2:0) at every second column and row, quantised in 16 px
//! blocks. On such frames the redness centroid of a 5 px light scatters 0.14 px
//! (libjpeg-turbo, quality 75) against 0.025 px on a full-chroma frame, while the luma
//! centroid ([`super::luma`]) scatters 0.07 px. The frame says which it is: an
//! upsampled chroma plane has almost no pixel-to-pixel detail, while full-resolution
//! chroma carries at least the sensor's noise in every pixel.
//!
//! The test compares the mean absolute horizontal difference of chroma (R - G) between
//! neighbouring pixels with that of luma, separately for pairs starting at even and at
//! odd columns, and takes the smaller ratio: a decoder that repeats each chroma sample
//! over two columns (a plain YUYV conversion) leaves no chroma difference inside a
//! pair, one that interpolates (JPEG's "fancy" upsampling) a quarter of the full one.
//! Horizontal only, so 4:2:2 is caught too; every 16th row. Measured (ten frames
//! each): the shared samples' renders 0.86 to 1.14, our renders 1.02 to 1.07; the
//! flight samples through libjpeg-turbo 4:2:0 at quality 50 0.046 to 0.057, 75 0.018
//! to 0.033, 95 0.015 to 0.026, through `jpeg-encoder` at 75 0.021 to 0.033; with the
//! chroma of each even pixel repeated on the odd one, 0.000. Pairs across an edge or
//! a snow speck (a luma step over 12 levels) are left out, and a frame with no luma
//! noise at all (a drawing, not a sensor's picture) counts as full.

use crate::image::RgbImage;

/// Chroma-to-luma detail ratio below which the chroma is taken as subsampled.
pub const SUBSAMPLED_BELOW: f64 = 0.3;
/// Rows between the rows looked at.
const ROW_STEP: usize = 16;
/// Neighbours further apart in luma than this (levels) are left out: edges, texture
/// and snow specks are luma detail that says nothing of the chroma's resolution.
const MAX_LUMA_STEP: i64 = 12;
/// Least mean luma difference (levels) of the pairs kept for the ratio to mean
/// anything: a noise-free frame (a synthetic drawing) has no detail in either.
const MIN_LUMA_DETAIL: f64 = 0.3;

/// How sharp a frame's chroma is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ChromaResolution {
    /// Every pixel has its own chroma (a render, a raw RGB sensor path).
    Full,
    /// Chroma interpolated between fewer samples (YUYV, MJPG): the lights are placed
    /// by their luma.
    Reduced,
}

impl ChromaResolution {
    /// Looks at every 16th row of the frame (about 0.6 % of a 640x480 frame's pixels
    /// twice over). A frame without luma detail (black, flat) counts as full: it holds
    /// no light to measure either way.
    pub fn of_frame(image: &RgbImage) -> ChromaResolution {
        match detail_ratio(image) {
            Some(r) if r < SUBSAMPLED_BELOW => ChromaResolution::Reduced,
            _ => ChromaResolution::Full,
        }
    }
}

/// The smaller, over the two pair phases, of mean |R - G difference| over mean |luma
/// difference| (JFIF weights x256) between horizontal neighbours no more than
/// [`MAX_LUMA_STEP`] apart in luma; `None` when a phase has too little luma detail.
pub fn detail_ratio(image: &RgbImage) -> Option<f64> {
    let (mut chroma, mut luma, mut pairs) = ([0u64; 2], [0u64; 2], [0u64; 2]);
    if image.width() < 2 {
        return None;
    }
    for y in (ROW_STEP / 2..image.height()).step_by(ROW_STEP) {
        let row = image.row(y);
        let px = |x: usize| {
            let p = &row[3 * x..3 * x + 3];
            let (r, g, b) = (p[0] as i64, p[1] as i64, p[2] as i64);
            ((r - g) * 256, 77 * r + 150 * g + 29 * b)
        };
        let mut a = px(0);
        for x in 1..image.width() {
            let b = px(x);
            let phase = (x - 1) % 2;
            let step = (b.1 - a.1).unsigned_abs();
            if step <= (MAX_LUMA_STEP * 256) as u64 {
                chroma[phase] += (b.0 - a.0).unsigned_abs();
                luma[phase] += step;
                pairs[phase] += 1;
            }
            a = b;
        }
    }
    let detail = |p: usize| luma[p] as f64 / 256.0 / pairs[p].max(1) as f64;
    if detail(0) < MIN_LUMA_DETAIL || detail(1) < MIN_LUMA_DETAIL {
        return None;
    }
    Some(
        (0..2)
            .map(|p| chroma[p] as f64 / luma[p] as f64)
            .fold(f64::INFINITY, f64::min),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame of grey texture with independent per-channel noise, optionally with its
    /// chroma averaged over column pairs (as YUYV carries it).
    fn frame(pairs: bool) -> Vec<u8> {
        let (w, h) = (64, 48);
        let mut state = 12345u64;
        let mut rand = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) % 9) as i32 - 4
        };
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let base = 110 + (20.0 * (x as f64 * 0.3 + y as f64 * 0.2).sin()) as i32;
                for c in 0..3 {
                    data[3 * (y * w + x) + c] = (base + rand()).clamp(0, 255) as u8;
                }
            }
        }
        if pairs {
            for y in 0..h {
                for x in (0..w).step_by(2) {
                    let (i, j) = (3 * (y * w + x), 3 * (y * w + x + 1));
                    let luma = |k: usize| {
                        (data[k] as i32 * 77 + data[k + 1] as i32 * 150 + data[k + 2] as i32 * 29)
                            / 256
                    };
                    let (ya, yb) = (luma(i), luma(j));
                    // The pair's mean colour difference, put back on each pixel's luma.
                    let d =
                        [0, 1, 2].map(|c| (data[i + c] as i32 - ya + data[j + c] as i32 - yb) / 2);
                    for c in 0..3 {
                        data[i + c] = (ya + d[c]).clamp(0, 255) as u8;
                        data[j + c] = (yb + d[c]).clamp(0, 255) as u8;
                    }
                }
            }
        }
        data
    }

    #[test]
    fn tells_full_from_paired_chroma() {
        let full = frame(false);
        let image = RgbImage::new(64, 48, 192, &full).unwrap();
        assert_eq!(ChromaResolution::of_frame(&image), ChromaResolution::Full);
        let paired = frame(true);
        let image = RgbImage::new(64, 48, 192, &paired).unwrap();
        assert!(
            detail_ratio(&image).unwrap() < SUBSAMPLED_BELOW,
            "{:?}",
            detail_ratio(&image)
        );
        assert_eq!(
            ChromaResolution::of_frame(&image),
            ChromaResolution::Reduced
        );
    }

    #[test]
    fn a_flat_frame_counts_as_full() {
        let flat = vec![7u8; 64 * 48 * 3];
        let image = RgbImage::new(64, 48, 192, &flat).unwrap();
        assert_eq!(detail_ratio(&image), None);
        assert_eq!(ChromaResolution::of_frame(&image), ChromaResolution::Full);
    }
}
