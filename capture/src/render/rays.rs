//! The per-camera ray table: one undistorted viewing ray per sub-pixel sample.
//!
//! The lens does not move with the pose, so undistorting every sample position
//! (an iterative solve in [`Camera::pixel_to_normalized`]) is done once per camera
//! and stored as normalised (x, y) coordinates in `f32`. `f32` holds them to about
//! 1e-7 relative, i.e. below 1e-4 px, far inside what the moire phase needs.
//!
//! Samples sit on a regular `n x n` grid inside each pixel, with pixel centres at
//! integer coordinates (the OpenCV convention `Camera::project` uses):
//! offsets `(i + 0.5) / n - 0.5`, `i = 0 .. n`.

use estimator::Camera;
use nalgebra::Point2;
use rayon::prelude::*;

/// Normalised rays of every sample of every pixel, pixel-major (`n * n` per pixel),
/// and of every pixel corner (`(width + 1) x (height + 1)`, at half-integer
/// positions): the corners bound each pixel's footprint.
#[derive(Debug, Clone)]
pub struct RayTable {
    width: usize,
    height: usize,
    n: usize,
    rays: Vec<[f32; 2]>,
    corners: Vec<[f32; 2]>,
}

impl RayTable {
    /// Undistorts every sample position of `camera` at `n x n` samples a pixel.
    pub fn new(camera: &Camera, n: usize) -> RayTable {
        let (width, height) = (camera.width() as usize, camera.height() as usize);
        let per_px = n * n;
        let mut rays = vec![[0.0f32; 2]; width * height * per_px];
        let offsets: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) / n as f64 - 0.5).collect();
        rays.par_chunks_mut(width * per_px)
            .enumerate()
            .for_each(|(v, row)| {
                for (u, px) in row.chunks_mut(per_px).enumerate() {
                    for (k, ray) in px.iter_mut().enumerate() {
                        let p = Point2::new(u as f64 + offsets[k % n], v as f64 + offsets[k / n]);
                        let m = camera.pixel_to_normalized(p);
                        *ray = [m.x as f32, m.y as f32];
                    }
                }
            });
        let mut corners = vec![[0.0f32; 2]; (width + 1) * (height + 1)];
        corners
            .par_chunks_mut(width + 1)
            .enumerate()
            .for_each(|(v, row)| {
                for (u, ray) in row.iter_mut().enumerate() {
                    let p = Point2::new(u as f64 - 0.5, v as f64 - 0.5);
                    let m = camera.pixel_to_normalized(p);
                    *ray = [m.x as f32, m.y as f32];
                }
            });
        RayTable {
            width,
            height,
            n,
            rays,
            corners,
        }
    }

    /// The rays of the pixel corners, row-major, `width + 1` a row.
    pub fn corners(&self) -> &[[f32; 2]] {
        &self.corners
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// Samples per pixel side.
    pub fn samples_per_side(&self) -> usize {
        self.n
    }
    /// The `n * n` rays of one image row, pixel after pixel.
    #[inline]
    pub fn row(&self, v: usize) -> &[[f32; 2]] {
        let per_row = self.width * self.n * self.n;
        &self.rays[v * per_row..(v + 1) * per_row]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_reproject_onto_their_sample_positions() {
        let cam = Camera::default_eyecam();
        let table = RayTable::new(&cam, 4);
        for &(u, v) in &[(0usize, 0usize), (639, 479), (350, 240), (17, 400)] {
            let px = &table.row(v)[u * 16..(u + 1) * 16];
            for (k, r) in px.iter().enumerate() {
                let n = nalgebra::Vector2::new(r[0] as f64, r[1] as f64);
                let back = cam.normalized_to_pixel(n);
                let want_u = u as f64 + ((k % 4) as f64 + 0.5) / 4.0 - 0.5;
                let want_v = v as f64 + ((k / 4) as f64 + 0.5) / 4.0 - 0.5;
                assert!((back.x - want_u).abs() < 1e-3 && (back.y - want_v).abs() < 1e-3);
            }
        }
    }
}
