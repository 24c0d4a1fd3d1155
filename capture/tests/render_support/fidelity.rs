//! Image statistics that say how a frame was made, beyond where things are: how deep
//! the fringes are, how sharp the sensor is (the rulings' own fundamentals seen
//! through lens blur and pixel area), how noisy, how bright. Both the reference frames
//! and ours go through this code, with the known pose.
#![allow(dead_code)]

use estimator::{Camera, Grating, Pose, RgbImage, Target};
use nalgebra::{DMatrix, DVector, Point2, Vector2, Vector3};
use std::f64::consts::TAU;

/// The display gamma both renderers encode with (the back-light's known colour ratios
/// read back through it: see `capture/src/render/post.rs`).
pub const GAMMA: f64 = 2.2;

/// 8-bit level to linear light.
pub fn linear(level: u8) -> f64 {
    (level as f64 / 255.0).powf(GAMMA)
}

/// Where a pixel centre's ray meets the top layer, and its horizontal tangent.
pub fn back_project(
    cam: &Camera,
    pose: &Pose,
    u: f64,
    v: f64,
) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let d = pose.rotation * cam.pixel_ray(Point2::new(u, v));
    if d.z > -1e-6 {
        return None;
    }
    let g = Vector2::new(d.x, d.y) / -d.z;
    let c = pose.position;
    Some((Vector2::new(c.x, c.y) + g * c.z, g))
}

/// The pixel box (inclusive) around the image of a target rectangle, grown by `grow` px;
/// None when any corner is out of view.
pub fn image_box(
    cam: &Camera,
    pose: &Pose,
    min: Vector2<f64>,
    max: Vector2<f64>,
    grow: f64,
) -> Option<[usize; 4]> {
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for k in 0..9 {
        let (fx, fy) = ((k % 3) as f64 * 0.5, (k / 3) as f64 * 0.5);
        let p = Vector3::new(
            min.x + (max.x - min.x) * fx,
            min.y + (max.y - min.y) * fy,
            0.0,
        );
        let px = cam.project(&pose.target_to_camera(&p))?;
        b = [
            b[0].min(px.x),
            b[1].min(px.y),
            b[2].max(px.x),
            b[3].max(px.y),
        ];
    }
    let (w, h) = (cam.width() as f64, cam.height() as f64);
    if b[0] - grow < 0.0 || b[1] - grow < 0.0 || b[2] + grow > w - 1.0 || b[3] + grow > h - 1.0 {
        return None;
    }
    Some([
        (b[0] - grow).floor() as usize,
        (b[1] - grow).floor() as usize,
        (b[2] + grow).ceil() as usize,
        (b[3] + grow).ceil() as usize,
    ])
}

/// One pixel inside a strip.
#[derive(Debug, Clone, Copy)]
pub struct StripPixel {
    pub u: usize,
    pub v: usize,
    pub along: f64,
    /// Top ruling phase 2 pi (s - start) / L.
    pub top: f64,
    /// Bottom ruling phase 2 pi (s' - start) / L + psi.
    pub bottom: f64,
    /// Linear grey, mean of the three channels.
    pub lin: f64,
    pub level: [u8; 3],
}

/// Pixels whose centre ray meets the strip at least `margin` m inside its outline.
pub fn strip_pixels(
    img: &RgbImage,
    cam: &Camera,
    target: &Target,
    g: &Grating,
    pose: &Pose,
    margin: f64,
) -> Option<Vec<StripPixel>> {
    let (min, max) = (g.point(g.start, g.band[0]), g.point(g.end, g.band[1]));
    let bb = image_box(cam, pose, min, max, 3.0)?;
    let mut out = Vec::new();
    for v in bb[1]..=bb[3] {
        for u in bb[0]..=bb[2] {
            let Some((p, t)) = back_project(cam, pose, u as f64, v as f64) else {
                continue;
            };
            let (along, across) = g.strip_coords(p);
            if along < g.start + margin
                || along > g.end - margin
                || across < g.band[0] + margin
                || across > g.band[1] - margin
            {
                continue;
            }
            let bottom = p + t * target.stack.displacement_ratio(t.norm());
            let (along_b, _) = g.strip_coords(bottom);
            let level = img.rgb(u, v);
            out.push(StripPixel {
                u,
                v,
                along,
                top: TAU * (along - g.start) / g.wavelength,
                bottom: TAU * (along_b - g.start) / g.wavelength + g.phase_offset,
                lin: level.iter().map(|&l| linear(l)).sum::<f64>() / 3.0,
                level,
            });
        }
    }
    Some(out)
}

/// A strip's brightness decomposed on the terms a product of two square-wave rulings
/// seen through a sensor carries, in linear light. Amplitudes are relative to the mean.
#[derive(Debug, Clone, Copy)]
pub struct StripFit {
    pub mean: f64,
    /// The moire fundamental (phase bottom - top) and its second harmonic.
    pub moire: f64,
    pub moire2: f64,
    /// The top ruling's own fundamental, which only the sensor's blur and pixel area
    /// attenuate: its amplitude measures the MTF at `top_freq`.
    pub top: f64,
    pub bottom: f64,
    /// Top ruling frequency in the image, cycles per pixel (mean over the strip).
    pub top_freq: f64,
    /// Standard error of `top` (from the residual and the basis' conditioning).
    pub top_sigma: f64,
    pub residual: f64,
    pub pixels: usize,
}

/// Least-squares fit of the strip pixels on 1, moire, 2 moire, top, bottom and sum terms.
pub fn fit_strip(px: &[StripPixel], cam: &Camera, pose: &Pose, g: &Grating) -> Option<StripFit> {
    const K: usize = 11;
    if px.len() < 4 * K {
        return None;
    }
    let basis = |p: &StripPixel| {
        let m = p.bottom - p.top;
        let s = p.bottom + p.top;
        [
            1.0,
            m.cos(),
            m.sin(),
            (2.0 * m).cos(),
            (2.0 * m).sin(),
            p.top.cos(),
            p.top.sin(),
            p.bottom.cos(),
            p.bottom.sin(),
            s.cos(),
            s.sin(),
        ]
    };
    let a = DMatrix::from_fn(px.len(), K, |r, c| basis(&px[r])[c]);
    let y = DVector::from_iterator(px.len(), px.iter().map(|p| p.lin));
    let ata = a.transpose() * &a;
    let inv = ata.clone().try_inverse()?;
    let x = &inv * (a.transpose() * &y);
    let res = &y - &a * &x;
    let dof = (px.len() - K) as f64;
    let s2 = res.norm_squared() / dof;
    let amp = |i: usize| (x[i] * x[i] + x[i + 1] * x[i + 1]).sqrt() / x[0];
    let sig = |i: usize| (s2 * 0.5 * (inv[(i, i)] + inv[(i + 1, i + 1)])).sqrt() / x[0];
    // Top-ruling frequency: phase gradient across one pixel, on a sparse subset.
    let mut freq = (0.0, 0);
    for p in px.iter().step_by(17) {
        let (u, v) = (p.u as f64, p.v as f64);
        let (Some((a0, _)), Some((au, _)), Some((av, _))) = (
            back_project(cam, pose, u, v),
            back_project(cam, pose, u + 1.0, v),
            back_project(cam, pose, u, v + 1.0),
        ) else {
            continue;
        };
        let s = |q: Vector2<f64>| g.strip_coords(q).0 / g.wavelength;
        let (du, dv) = (s(au) - s(a0), s(av) - s(a0));
        freq.0 += (du * du + dv * dv).sqrt();
        freq.1 += 1;
    }
    Some(StripFit {
        mean: x[0],
        moire: amp(1),
        moire2: amp(3),
        top: amp(5),
        bottom: amp(7),
        top_freq: freq.0 / freq.1.max(1) as f64,
        top_sigma: sig(5),
        residual: s2.sqrt(),
        pixels: px.len(),
    })
}

/// Mean square of the second difference along image rows inside the strip, in 8-bit
/// levels squared (white noise of sigma s alone gives 6 s^2): the strip's content near
/// the Nyquist frequency.
pub fn row_curvature(px: &[StripPixel], img: &RgbImage) -> f64 {
    let inside: std::collections::HashSet<(usize, usize)> = px.iter().map(|p| (p.u, p.v)).collect();
    let (mut sum, mut n) = (0.0, 0usize);
    for p in px {
        if p.u == 0 || !inside.contains(&(p.u - 1, p.v)) || !inside.contains(&(p.u + 1, p.v)) {
            continue;
        }
        let g = |u: usize| img.rgb(u, p.v).iter().map(|&l| l as f64).sum::<f64>() / 3.0;
        let c = g(p.u - 1) - 2.0 * g(p.u) + g(p.u + 1);
        sum += c * c;
        n += 1;
    }
    sum / n.max(1) as f64
}

/// Levels of a plain patch of the enclosure: per channel mean, the spread about a
/// fitted plane, the spread estimated from horizontal neighbour differences (equal
/// for white noise; smaller when the noise is blurred), and the correlation of the
/// noise between channels (mean of the three pairs, from the same differences).
#[derive(Debug, Clone, Copy)]
pub struct Patch {
    pub mean: [f64; 3],
    pub spread: [f64; 3],
    pub neighbour_spread: [f64; 3],
    pub correlation: f64,
    pub pixels: usize,
}

pub fn flat_patch(
    img: &RgbImage,
    cam: &Camera,
    pose: &Pose,
    min: Vector2<f64>,
    max: Vector2<f64>,
) -> Option<Patch> {
    let bb = image_box(cam, pose, min, max, 0.0)?;
    let mut rows: Vec<(usize, usize)> = Vec::new();
    for v in bb[1]..=bb[3] {
        for u in bb[0]..=bb[2] {
            let Some((p, _)) = back_project(cam, pose, u as f64, v as f64) else {
                continue;
            };
            if p.x >= min.x && p.x <= max.x && p.y >= min.y && p.y <= max.y {
                rows.push((u, v));
            }
        }
    }
    if rows.len() < 100 {
        return None;
    }
    let set: std::collections::HashSet<(usize, usize)> = rows.iter().copied().collect();
    let mut out = Patch {
        mean: [0.0; 3],
        spread: [0.0; 3],
        neighbour_spread: [0.0; 3],
        correlation: 0.0,
        pixels: rows.len(),
    };
    let mut cov = [[0.0; 3]; 3];
    for &(u, v) in &rows {
        if set.contains(&(u + 1, v)) {
            let (a, b) = (img.rgb(u, v), img.rgb(u + 1, v));
            let d = [0, 1, 2].map(|c| b[c] as f64 - a[c] as f64);
            for i in 0..3 {
                for j in 0..3 {
                    cov[i][j] += d[i] * d[j];
                }
            }
        }
    }
    out.correlation = [(0, 1), (0, 2), (1, 2)]
        .iter()
        .map(|&(i, j)| cov[i][j] / (cov[i][i] * cov[j][j]).sqrt())
        .sum::<f64>()
        / 3.0;
    for c in 0..3 {
        let a = DMatrix::from_fn(rows.len(), 3, |r, k| {
            [1.0, rows[r].0 as f64, rows[r].1 as f64][k]
        });
        let y = DVector::from_iterator(
            rows.len(),
            rows.iter().map(|&(u, v)| img.rgb(u, v)[c] as f64),
        );
        let x = (a.transpose() * &a).try_inverse()? * (a.transpose() * &y);
        let res = &y - &a * &x;
        out.mean[c] = y.mean();
        out.spread[c] = (res.norm_squared() / (rows.len() - 3) as f64).sqrt();
        let (mut s, mut n) = (0.0, 0);
        for &(u, v) in &rows {
            if set.contains(&(u + 1, v)) {
                let d = img.rgb(u + 1, v)[c] as f64 - img.rgb(u, v)[c] as f64;
                s += d * d;
                n += 1;
            }
        }
        out.neighbour_spread[c] = (s / (2 * n.max(1)) as f64).sqrt();
    }
    Some(out)
}

/// Radial profile of a red light: mean level per channel in bins of `bin` radii out to
/// `reach` radii, distance measured on the target (back-projected pixel centres).
pub fn light_profile(
    img: &RgbImage,
    cam: &Camera,
    target: &Target,
    pose: &Pose,
    light: usize,
    bin: f64,
    reach: f64,
) -> Option<Vec<[f64; 3]>> {
    let c = target.light_positions()[light];
    let r = target.lights.radius;
    let e = Vector2::new(reach * r, reach * r);
    let bb = image_box(cam, pose, c - e, c + e, 2.0)?;
    let n = (reach / bin).ceil() as usize;
    let mut acc = vec![([0.0; 3], 0usize); n];
    for v in bb[1]..=bb[3] {
        for u in bb[0]..=bb[2] {
            let Some((p, _)) = back_project(cam, pose, u as f64, v as f64) else {
                continue;
            };
            let k = ((p - c).norm() / r / bin) as usize;
            if k < n {
                for (a, l) in acc[k].0.iter_mut().zip(img.rgb(u, v)) {
                    *a += l as f64;
                }
                acc[k].1 += 1;
            }
        }
    }
    Some(
        acc.into_iter()
            .map(|(s, m)| s.map(|x| if m > 0 { x / m as f64 } else { f64::NAN }))
            .collect(),
    )
}

/// Floor statistics outside the enclosure: mean level per channel and the mean
/// absolute difference of horizontal neighbours (texture sharpness plus noise).
pub fn floor_stats(img: &RgbImage, cam: &Camera, target: &Target, pose: &Pose) -> ([f64; 3], f64) {
    let (b, grow) = (&target.body, 0.01);
    let (mut sum, mut n, mut diff, mut m) = ([0.0; 3], 0usize, 0.0, 0usize);
    let outside = |u: usize, v: usize| {
        back_project(cam, pose, u as f64, v as f64).is_some_and(|(p, _)| {
            p.x < b.min[0] - grow
                || p.x > b.max[0] + grow
                || p.y < b.min[1] - grow
                || p.y > b.max[1] + grow
        })
    };
    for v in (0..img.height()).step_by(3) {
        for u in (0..img.width() - 1).step_by(3) {
            if !outside(u, v) || !outside(u + 1, v) {
                continue;
            }
            let (a, c) = (img.rgb(u, v), img.rgb(u + 1, v));
            for ch in 0..3 {
                sum[ch] += a[ch] as f64;
            }
            n += 1;
            diff += a
                .iter()
                .zip(&c)
                .map(|(x, y)| (*x as f64 - *y as f64).abs())
                .sum::<f64>()
                / 3.0;
            m += 1;
        }
    }
    (sum.map(|s| s / n.max(1) as f64), diff / m.max(1) as f64)
}
