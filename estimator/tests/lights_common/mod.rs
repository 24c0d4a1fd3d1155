//! Frames drawn by the tests themselves: the five lights as discs on the target plane,
//! seen through the camera model from a known pose (4x4 supersampled), on a grey board,
//! plus the faults of the held-out sets (red object, colour cast, snow, black).
#![allow(dead_code, clippy::needless_range_loop)]

use estimator::{Camera, Pose, RgbFrame, Target};
use nalgebra::{Point2, Vector2, Vector3};

pub const LIGHT_RGB: [f64; 3] = [250.0, 70.0, 60.0];
pub const BOARD_RGB: [f64; 3] = [92.0, 94.0, 104.0];

/// A red disc on a plane Z = `z` of the target frame (a light, or an object on the floor).
#[derive(Debug, Clone, Copy)]
pub struct Disc {
    pub centre: Vector2<f64>,
    pub z: f64,
    pub radius: f64,
    pub rgb: [f64; 3],
}

pub fn lights(target: &Target) -> Vec<Disc> {
    target
        .light_positions()
        .iter()
        .map(|c| Disc {
            centre: *c,
            z: 0.0,
            radius: target.lights.radius,
            rgb: LIGHT_RGB,
        })
        .collect()
}

/// Where the target point lands in the distorted image.
pub fn project(camera: &Camera, pose: &Pose, p: Vector3<f64>) -> Option<Point2<f64>> {
    camera.project(&pose.target_to_camera(&p))
}

/// The true light pixels A..E.
pub fn true_pixels(camera: &Camera, target: &Target, pose: &Pose) -> [Point2<f64>; 5] {
    target
        .light_positions()
        .map(|w| project(camera, pose, Vector3::new(w.x, w.y, 0.0)).unwrap())
}

/// Draws discs over a uniform board with a little deterministic texture. Discs below
/// the top layer (objects on the floor) are hidden where the target's opaque body
/// (`body.min..body.max` at Z = 0) is in the way.
pub fn render(camera: &Camera, pose: &Pose, discs: &[Disc]) -> RgbFrame {
    render_with_body(camera, pose, discs, &Target::default_thesis())
}

pub fn render_with_body(camera: &Camera, pose: &Pose, discs: &[Disc], target: &Target) -> RgbFrame {
    let body = &target.body;
    let (w, h) = (camera.width() as usize, camera.height() as usize);
    let mut frame = RgbFrame::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let t = (((x * 7 + y * 13) % 11) as f64 - 5.0) * 0.8;
            let i = 3 * (y * w + x);
            for c in 0..3 {
                frame.data[i + c] = (BOARD_RGB[c] + t).round() as u8;
            }
        }
    }
    for d in discs {
        let Some(c) = project(camera, pose, Vector3::new(d.centre.x, d.centre.y, d.z)) else {
            continue;
        };
        let depth = pose
            .target_to_camera(&Vector3::new(d.centre.x, d.centre.y, d.z))
            .z;
        let r_px = camera.focal().0 * d.radius / depth * 1.3 + 3.0;
        let (x0, x1) = (
            (c.x - r_px).floor().max(0.0),
            (c.x + r_px).ceil().min(w as f64 - 1.0),
        );
        let (y0, y1) = (
            (c.y - r_px).floor().max(0.0),
            (c.y + r_px).ceil().min(h as f64 - 1.0),
        );
        if x1 < x0 || y1 < y0 {
            continue;
        }
        for y in y0 as usize..=y1 as usize {
            for x in x0 as usize..=x1 as usize {
                let mut cover = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let px = Point2::new(
                            x as f64 + (sx as f64 + 0.5) / 4.0 - 0.5,
                            y as f64 + (sy as f64 + 0.5) / 4.0 - 0.5,
                        );
                        let ray = pose.camera_to_target_dir(&camera.pixel_ray(px));
                        let s = (d.z - pose.position.z) / ray.z;
                        let s_top = -pose.position.z / ray.z;
                        let top = pose.position + ray * s_top;
                        let hidden = d.z < 0.0
                            && s_top > 0.0
                            && (body.min[0]..=body.max[0]).contains(&top.x)
                            && (body.min[1]..=body.max[1]).contains(&top.y);
                        if s > 0.0 && !hidden {
                            let hit = pose.position + ray * s;
                            if (Vector2::new(hit.x, hit.y) - d.centre).norm() <= d.radius {
                                cover += 1.0 / 16.0;
                            }
                        }
                    }
                }
                if cover > 0.0 {
                    let i = 3 * (y * w + x);
                    for c in 0..3 {
                        let old = frame.data[i + c] as f64;
                        frame.data[i + c] = (old * (1.0 - cover) + d.rgb[c] * cover).round() as u8;
                    }
                }
            }
        }
    }
    frame
}

/// A colour cast: per-channel gain and offset.
pub fn tint(frame: &mut RgbFrame, gain: [f64; 3], offset: [f64; 3]) {
    for px in frame.data.chunks_exact_mut(3) {
        for c in 0..3 {
            px[c] = (px[c] as f64 * gain[c] + offset[c])
                .round()
                .clamp(0.0, 255.0) as u8;
        }
    }
}

/// Coloured snow: 2x2 flakes of random colour (some of them pure red) over a fraction
/// of the frame.
pub fn coloured_snow(frame: &mut RgbFrame, fraction: f64, seed: u64) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        s >> 33
    };
    let (w, h) = (frame.width, frame.height);
    let flakes = (fraction * (w * h) as f64 / 4.0) as usize;
    for k in 0..flakes {
        let (x, y) = (next() as usize % (w - 1), next() as usize % (h - 1));
        let rgb = if k % 4 == 0 {
            [255, 20, 20]
        } else {
            [next() as u8, next() as u8, next() as u8]
        };
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let i = 3 * ((y + dy) * w + x + dx);
            frame.data[i..i + 3].copy_from_slice(&rgb);
        }
    }
}

/// Salt noise: a fraction of pixels set to white (deterministic pseudo-random).
pub fn snow(frame: &mut RgbFrame, fraction: f64, seed: u64) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let n = frame.width * frame.height;
    for i in 0..n {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        if ((s >> 33) as f64 / (1u64 << 31) as f64) < fraction {
            frame.data[3 * i..3 * i + 3].copy_from_slice(&[255, 255, 255]);
        }
    }
}
