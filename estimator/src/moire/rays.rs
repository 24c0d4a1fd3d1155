//! Viewing rays of the image, precomputed once per camera, on a grid of pixel blocks.
//!
//! The per-frame path never undistorts an image: it needs, for each (block of) pixels,
//! the normalised undistorted ray, which only depends on the camera. Blocks of
//! `block x block` pixels are summed before use: the moire period is ~21 px at 640x480
//! (f k L / d, the same at every height), so 2x2 blocks lose nothing of the fringe
//! while they halve the aliased fine ruling and quarter the per-frame work; larger
//! sensors get proportionally larger blocks, keeping the work constant.

use super::model::StripModel;
use crate::camera::Camera;
use crate::image::RgbImage;
use crate::target::Pitch;
use nalgebra::{Point2, Vector2};

/// Blocks per apparent fine moire period.
pub const BLOCKS_PER_PERIOD: f64 = 10.0;

/// Normalised rays at the centre of every block of a camera's image.
#[derive(Debug, Clone)]
pub struct RayTable {
    block: usize,
    cols: usize,
    rows: usize,
    rays: Vec<[f32; 2]>,
}

impl RayTable {
    /// The table for a camera and a target's strips: blocks of about a tenth of the
    /// apparent fine moire period (f k L / d pixels).
    pub fn for_strips(camera: &Camera, strips: &[StripModel]) -> RayTable {
        let fine_period_px = strips
            .iter()
            .filter(|s| s.pitch == Pitch::Fine)
            .map(|s| camera.focal().0 * std::f64::consts::TAU / s.phase_per_tangent())
            .fold(f64::INFINITY, f64::min);
        let block = if fine_period_px.is_finite() {
            ((fine_period_px / BLOCKS_PER_PERIOD).round() as usize).clamp(1, 8)
        } else {
            1
        };
        RayTable::new(camera, block)
    }

    pub fn new(camera: &Camera, block: usize) -> RayTable {
        let block = block.max(1);
        let cols = camera.width() as usize / block;
        let rows = camera.height() as usize / block;
        let half = (block as f64 - 1.0) / 2.0;
        let (fx, fy) = camera.focal();
        let (cu, cv) = camera.principal_point();
        let dist = camera.distortion();
        let mut rays = Vec::with_capacity(cols * rows);
        for by in 0..rows {
            // Newton on the distortion from the neighbouring block's ray: one or two
            // steps instead of a cold start (the table is rebuilt when the lens is
            // learnt, on the frame path).
            let mut n: Option<Vector2<f64>> = None;
            for bx in 0..cols {
                let px = Point2::new((bx * block) as f64 + half, (by * block) as f64 + half);
                let target = Vector2::new((px.x - cu) / fx, (px.y - cv) / fy);
                let warm = n.and_then(|mut m| {
                    for _ in 0..8 {
                        let err = dist.apply(m) - target;
                        if err.norm_squared() < 1e-26 {
                            return Some(m);
                        }
                        m -= dist.jacobian(m).try_inverse()? * err;
                    }
                    None
                });
                let ray = warm.unwrap_or_else(|| camera.pixel_to_normalized(px));
                n = ray.iter().all(|v| v.is_finite()).then_some(ray);
                rays.push([ray.x as f32, ray.y as f32]);
            }
        }
        RayTable {
            block,
            cols,
            rows,
            rays,
        }
    }

    pub fn block(&self) -> usize {
        self.block
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Normalised ray of block (bx, by); both must be in range.
    #[inline]
    pub fn ray(&self, bx: usize, by: usize) -> Vector2<f64> {
        let r = self.rays[by * self.cols + bx];
        Vector2::new(r[0] as f64, r[1] as f64)
    }

    /// Pixel coordinate of a block's centre.
    #[inline]
    pub fn centre_px(&self, bx: f64, by: f64) -> Point2<f64> {
        let half = (self.block as f64 - 1.0) / 2.0;
        Point2::new(bx * self.block as f64 + half, by * self.block as f64 + half)
    }

    /// Sum of the linear light (R+G+B, the display gamma undone) of the pixels of block
    /// (bx, by). In linear light the rulings' terms add to the moire, as the alias
    /// model ([`super::alias`]) has them; through the gamma they would also mix with
    /// it, making terms no model predicts (that cost the 0.55 m hover a tenth of its
    /// fixes and 0.01 degrees of roll).
    #[inline]
    pub fn block_grey(&self, image: &RgbImage, bx: usize, by: usize) -> f64 {
        let b = self.block;
        let lut = linear_levels();
        let mut sum = 0f32;
        for y in by * b..by * b + b {
            let row = image.row(y);
            for &v in &row[3 * bx * b..3 * (bx * b + b)] {
                sum += lut[v as usize];
            }
        }
        sum as f64
    }
}

/// Display gamma the frames are assumed to carry (the samples' renderer and the usual
/// camera encoding; an error of 0.1 in it leaves a mixing a twentieth of the full one).
pub const GAMMA: f64 = 2.2;

/// Linear light of each 8-bit level, on the 0-255 scale.
pub fn linear_levels() -> &'static [f32; 256] {
    static LUT: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| (255.0 * (i as f64 / 255.0).powf(GAMMA)) as f32))
}
