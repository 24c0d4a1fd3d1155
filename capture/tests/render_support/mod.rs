//! Measurements shared by the renderer's tests: both the reference frames and ours
//! go through the same code, and the truth is always the known pose.
#![allow(dead_code)]

pub mod fidelity;
pub mod likeness;
pub mod scoring;

use estimator::{Camera, Grating, Pose, RgbImage, Target};
use nalgebra::{Point2, Vector3};
use std::path::{Path, PathBuf};

/// `../shared/samples` beside the workspace, or None (with the skip message).
pub fn samples_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/samples");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping: ../shared/samples not found");
        None
    }
}

/// (frame, kind, pose) rows of a truth.csv.
pub fn truth(path: &Path) -> Vec<(usize, String, Pose)> {
    let text = std::fs::read_to_string(path).expect("truth.csv readable");
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n: Vec<f64> = f[3..10]
                .iter()
                .map(|x| x.parse().expect("number"))
                .collect();
            let pose = Pose::from_wxyz(Vector3::new(n[0], n[1], n[2]), n[3], n[4], n[5], n[6]);
            (f[0].parse().expect("frame"), f[2].to_string(), pose)
        })
        .collect()
}

/// An 8-bit RGB PNG as (width, height, packed bytes).
pub fn load_png(path: &Path) -> (usize, usize, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buf.truncate(info.buffer_size());
    (info.width as usize, info.height as usize, buf)
}

/// Red-weighted centroid in a square window of half-size `r` around `c`.
pub fn red_centroid(img: &RgbImage, c: Point2<f64>, r: i64) -> Option<Point2<f64>> {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    let (cu, cv) = (c.x.round() as i64, c.y.round() as i64);
    for v in cv - r..=cv + r {
        for u in cu - r..=cu + r {
            if u < 0 || v < 0 || u >= img.width() as i64 || v >= img.height() as i64 {
                return None;
            }
            let [red, g, b] = img.rgb(u as usize, v as usize);
            let w = (red as f64 - 0.5 * (g as f64 + b as f64) - 25.0).max(0.0);
            sx += w * u as f64;
            sy += w * v as f64;
            sw += w;
        }
    }
    (sw > 0.0).then(|| Point2::new(sx / sw, sy / sw))
}

/// The centroid window for a light seen from `pose`: the disc and its glow
/// (2.7 radii) plus blur; None when the light is not well inside the image.
pub fn light_window(
    cam: &Camera,
    target: &Target,
    pose: &Pose,
    light: usize,
) -> Option<(Point2<f64>, i64)> {
    let l = target.light_positions()[light];
    let cam_p = pose.target_to_camera(&Vector3::new(l.x, l.y, 0.0));
    let c = cam.project(&cam_p)?;
    let r = (cam.focal().0 * 2.7 * target.lights.radius / cam_p.z).ceil() as i64 + 3;
    cam.contains(&c, r as f64 + 1.0).then_some((c, r))
}

/// Moire phase of a strip along its centre line: least-squares fit of
/// a + b cos(Phi) + c sin(Phi), Phi(s) = 2 pi delta(s) / L + `psi`, delta the exact
/// displacement for the true pose; returns atan2(c, b). None when the strip is not
/// wholly in view.
pub fn strip_phase(
    img: &RgbImage,
    cam: &Camera,
    target: &Target,
    g: &Grating,
    pose: &Pose,
    psi: f64,
) -> Option<f64> {
    let n = 600;
    let margin = 0.02 * (g.end - g.start);
    let across = g.band_centre();
    let c = pose.position;
    let (mut sum, mut a) = ([0.0; 3], [[0.0; 3]; 3]);
    for i in 0..n {
        let s = g.start + margin + (g.end - g.start - 2.0 * margin) * i as f64 / (n - 1) as f64;
        let p = g.point(s, across);
        let px = cam.project(&pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0)))?;
        let v = img.grey_bilinear(px.x, px.y)?;
        let (dx, dy) = (p.x - c.x, p.y - c.y);
        let rho = (dx * dx + dy * dy).sqrt().max(1e-12);
        let d = target.stack.displacement(rho / c.z);
        let along = match g.axis {
            estimator::Axis::X => dx,
            estimator::Axis::Y => dy,
        };
        let phi = std::f64::consts::TAU * d * along / rho / g.wavelength + psi;
        let basis = [1.0, phi.cos(), phi.sin()];
        for r in 0..3 {
            sum[r] += basis[r] * v;
            for k in 0..3 {
                a[r][k] += basis[r] * basis[k];
            }
        }
    }
    let m = nalgebra::Matrix3::from_fn(|r, k| a[r][k]);
    let x = m.try_inverse()? * nalgebra::Vector3::from(sum);
    Some(x[2].atan2(x[1]))
}

/// An angle wrapped to (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}
