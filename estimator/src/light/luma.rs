//! A light's centre from the frame's luma, which every camera delivers at full
//! resolution.
//!
//! A light is red: the blob stage finds and measures it by its redness, a chroma
//! quantity. A real camera's chroma is not at full resolution: YUYV carries it at half
//! the columns, MJPG (JPEG 4:2:0) at half the columns and rows, quantised in 16 px
//! blocks, and where the encoder puts its chroma samples (centred on each 2x2 cell,
//! or on its first pixel) is the encoder's choice. The light is also brighter than the
//! board in luma (about 38 of 255 levels at the reference look), so a luma centroid
//! places it at full resolution and with no siting question. Measured on the flight
//! samples (RMS against the projected truth): on the renders themselves, redness
//! 0.025 px, luma 0.055 px; through libjpeg-turbo 4:2:0 at quality 75, redness 0.14 px
//! (0.74 px through `jpeg-encoder`, whose chroma sits half a pixel off), luma 0.077 px.
//! So the light stage keeps the redness centroid on full-chroma frames and places the
//! lights by luma on reduced-chroma ones ([`super::chroma`]).

use super::balance::Balance;
use crate::image::RgbImage;
use nalgebra::Point2;

/// Radius of the luma disc: the light's own radius (from its redness area) and one
/// pixel of blur. Measured on the samples through JPEG: 1.0 x radius + 1 gave 0.21 px
/// RMS, 1.5 x 0.25 px, 2 x 0.27 px (a wider disc takes in more of the quantisation
/// noise of the block around the light).
const RADIUS_SCALE: f64 = 1.0;
const RADIUS_ADD_PX: f64 = 1.0;
/// Width of the background annulus outside the disc, pixels (after a 1 px gap).
const RING_PX: f64 = 2.0;
/// Re-centring passes: the disc moves with the centroid, so the window ends up
/// symmetric about the light whatever the start (the redness centre may be half a
/// pixel off).
const PASSES: usize = 4;

/// Luma (JFIF weights, 0..=255) of pixel (x, y).
#[inline]
fn luma(image: &RgbImage, x: usize, y: usize) -> f64 {
    let p = image.rgb(x, y);
    0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
}

/// Which pixels of the disc may weigh: those red at all (balanced redness above
/// `min_redness`). A white speck of snow on a light is four times as bright in luma
/// as the light and would drag the centroid half a pixel; it is not red. A JPEG's
/// chroma is blurred wider than the light, so the light's own pixels all pass.
#[derive(Debug, Clone, Copy)]
pub struct RedGate<'a> {
    pub balance: &'a Balance,
    pub min_redness: i32,
}

/// The luma-weighted centroid of the light of `area` pixels near `start`, weights the
/// luma above the mean of a ring around the disc, over the disc's pixels that `gate`
/// lets in; `None` when the disc and ring do not fit in the image or the light is not
/// brighter than its ring.
pub fn centroid(
    image: &RgbImage,
    start: Point2<f64>,
    area: usize,
    gate: RedGate,
) -> Option<Point2<f64>> {
    let r = (area as f64 / std::f64::consts::PI).sqrt() * RADIUS_SCALE + RADIUS_ADD_PX;
    let (gap, outer) = (r + 1.0, r + 1.0 + RING_PX);
    let (w, h) = (image.width() as f64, image.height() as f64);
    let mut c = start;
    for _ in 0..PASSES {
        if !(c.x.is_finite() && c.y.is_finite()) {
            return None;
        }
        let (xa, xb) = ((c.x - outer).floor(), (c.x + outer).ceil());
        let (ya, yb) = ((c.y - outer).floor(), (c.y + outer).ceil());
        if xa < 0.0 || ya < 0.0 || xb >= w || yb >= h {
            return None;
        }
        let (xa, xb, ya, yb) = (xa as usize, xb as usize, ya as usize, yb as usize);
        let (mut ring, mut ring_n) = (0.0, 0.0);
        for y in ya..=yb {
            for x in xa..=xb {
                let d2 = (x as f64 - c.x).powi(2) + (y as f64 - c.y).powi(2);
                if d2 > gap * gap && d2 <= outer * outer {
                    ring += luma(image, x, y);
                    ring_n += 1.0;
                }
            }
        }
        let bg = ring / f64::max(ring_n, 1.0);
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in ya..=yb {
            for x in xa..=xb {
                let d2 = (x as f64 - c.x).powi(2) + (y as f64 - c.y).powi(2);
                if d2 > r * r || gate.balance.redness(&image.rgb(x, y)) <= gate.min_redness {
                    continue;
                }
                let wgt = (luma(image, x, y) - bg).max(0.0);
                sw += wgt;
                sx += wgt * x as f64;
                sy += wgt * y as f64;
            }
        }
        if sw.is_nan() || sw <= 0.0 {
            return None;
        }
        c = Point2::new(sx / sw, sy / sw);
    }
    Some(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNITY: Balance = Balance {
        gains: [256; 3],
        mean_level: 100.0,
        spread: 100.0,
    };

    /// A gate every pixel passes (grey test spots have no redness).
    fn open_gate() -> RedGate<'static> {
        RedGate {
            balance: &UNITY,
            min_redness: i32::MIN,
        }
    }

    /// A bright round spot on a flat board, centred off the pixel grid.
    fn spot(cx: f64, cy: f64) -> Vec<u8> {
        let (w, h) = (40, 30);
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                let v = 80.0 + 60.0 * (-d2 / (2.0 * 1.5 * 1.5)).exp();
                let i = 3 * (y * w + x);
                data[i..i + 3].copy_from_slice(&[v as u8, v as u8, v as u8]);
            }
        }
        data
    }

    #[test]
    fn finds_an_off_grid_spot_from_a_start_half_a_pixel_away() {
        let data = spot(17.3, 12.6);
        let image = RgbImage::new(40, 30, 120, &data).unwrap();
        let c = centroid(&image, Point2::new(17.8, 13.1), 20, open_gate()).unwrap();
        assert!(
            (c.x - 17.3).abs() < 0.05 && (c.y - 12.6).abs() < 0.05,
            "{c}"
        );
    }

    #[test]
    fn a_white_speck_on_a_red_spot_is_gated_out() {
        let (w, h) = (40, 30);
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let d2 = (x as f64 - 17.3).powi(2) + (y as f64 - 12.6).powi(2);
                let red = 60.0 * (-d2 / (2.0 * 1.5 * 1.5)).exp();
                let i = 3 * (y * w + x);
                data[i..i + 3].copy_from_slice(&[(85.0 + 2.0 * red) as u8, 85, 85]);
            }
        }
        let i = 3 * (13 * w + 18);
        data[i..i + 3].copy_from_slice(&[255, 255, 255]);
        let image = RgbImage::new(w, h, 3 * w, &data).unwrap();
        let start = Point2::new(17.5, 12.5);
        let gate = RedGate {
            balance: &UNITY,
            min_redness: 5,
        };
        // The gate cuts the spot's faint skirt on the pixel grid: a few hundredths.
        let c = centroid(&image, start, 20, gate).unwrap();
        assert!((c.x - 17.3).abs() < 0.1 && (c.y - 12.6).abs() < 0.1, "{c}");
        let dragged = centroid(&image, start, 20, open_gate()).unwrap();
        assert!(
            (dragged - c).norm() > 0.2,
            "the speck should drag an ungated centroid"
        );
    }

    #[test]
    fn refuses_a_spot_at_the_border_and_a_flat_frame() {
        let data = spot(1.0, 12.0);
        let image = RgbImage::new(40, 30, 120, &data).unwrap();
        assert!(centroid(&image, Point2::new(1.0, 12.0), 20, open_gate()).is_none());
        let flat = vec![90u8; 40 * 30 * 3];
        let image = RgbImage::new(40, 30, 120, &flat).unwrap();
        assert!(centroid(&image, Point2::new(20.0, 15.0), 20, open_gate()).is_none());
        assert!(centroid(&image, Point2::new(f64::NAN, 15.0), 20, open_gate()).is_none());
    }
}
