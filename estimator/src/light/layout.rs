//! Which five blobs are the target's lights, and which is which.
//!
//! Labels come from the geometry alone: A is the light inside the convex hull of the
//! other four, B the hull corner nearest A, then C, D, E around the hull (clockwise on
//! the screen, i.e. B->C->D turns with a positive cross product in pixel coordinates,
//! y down: seen from the camera the target reads like a map, C top left, D top right).
//! A labelled set is only accepted when it is a plausible rigid view of the known layout:
//! the homography of the four corners must predict A, must be the image of a plane
//! seen from in front (equal, orthogonal column norms in normalised coordinates), and
//! the blob sizes must match the light radius at the implied depths. A red object on
//! the floor rarely passes all of that; when two sets do, the stage refuses to guess.

use super::blob::Blob;
use crate::camera::Camera;
use crate::pnp::{solve_planar, PnpFit};
use crate::target::Target;
use nalgebra::{Matrix3, Point2, SMatrix, SVector, Vector2, Vector3};

/// Tolerances of the layout check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayoutOptions {
    /// A's distance from where the corners' homography puts it: pixels, plus
    /// `a_residual_rel` times the image diagonal of the hull.
    pub a_residual_px: f64,
    pub a_residual_rel: f64,
    /// Largest |h1|/|h2| - 1 and |cos(h1, h2)| (a rigid plane gives 0 and 0).
    pub max_anisotropy: f64,
    pub max_skew: f64,
    /// Blob radius against the radius the pose implies: allowed range of
    /// measured / (expected + blur_px).
    pub size_ratio: (f64, f64),
    pub blur_px: f64,
    /// Largest RMS and single reprojection error of the rigid five-light pose fit,
    /// pixels. Centroids are good to about 0.1 px (fits on the samples leave 0.05 px);
    /// a merged or misplaced blob is not. The margin allows for calibration error.
    pub max_rms_px: f64,
    pub max_residual_px: f64,
    /// Candidates tried in combinations (the strongest blobs).
    pub max_candidates: usize,
}

impl Default for LayoutOptions {
    fn default() -> Self {
        LayoutOptions {
            a_residual_px: 2.5,
            a_residual_rel: 0.01,
            max_anisotropy: 0.2,
            max_skew: 0.2,
            size_ratio: (0.25, 3.0),
            blur_px: 1.5,
            max_rms_px: 0.3,
            max_residual_px: 0.6,
            max_candidates: 10,
        }
    }
}

/// A labelled set that passed the checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Indices into the candidate list, A..E.
    pub index: [usize; 5],
    /// A's distance from its predicted position (the cut light's, when one is cut),
    /// pixels (approximate: normalised * f).
    pub a_residual_px: f64,
    /// The rigid pose fit of the lights (the four whole ones when one is cut).
    pub fit: PnpFit,
    /// The light (0..5 = A..E) cut by the image border, if one is.
    pub cut: Option<usize>,
}

/// The outcome of the search over candidate sets.
#[derive(Debug, Clone, PartialEq)]
pub enum Search {
    Found(Match),
    None,
    Ambiguous,
}

/// Orders five points as A..E (indices into `px`), or `None` when no point lies inside
/// the convex hull of the other four.
pub fn label(px: &[Point2<f64>; 5]) -> Option<[usize; 5]> {
    for a in 0..5 {
        let mut corners: Vec<usize> = (0..5).filter(|&i| i != a).collect();
        let cx = corners.iter().map(|&i| px[i].x).sum::<f64>() / 4.0;
        let cy = corners.iter().map(|&i| px[i].y).sum::<f64>() / 4.0;
        corners.sort_by(|&i, &j| {
            let ai = (px[i].y - cy).atan2(px[i].x - cx);
            let aj = (px[j].y - cy).atan2(px[j].x - cx);
            ai.total_cmp(&aj)
        });
        // Increasing atan2 in y-down coordinates turns with positive cross products.
        let cross = |o: Point2<f64>, p: Point2<f64>, q: Point2<f64>| {
            (p.x - o.x) * (q.y - o.y) - (p.y - o.y) * (q.x - o.x)
        };
        let convex = (0..4).all(|k| {
            let (p, q, r) = (
                px[corners[k]],
                px[corners[(k + 1) % 4]],
                px[corners[(k + 2) % 4]],
            );
            cross(p, q, r) > 0.0
        });
        let inside = (0..4).all(|k| cross(px[corners[k]], px[corners[(k + 1) % 4]], px[a]) > 0.0);
        if !(convex && inside) {
            continue;
        }
        let nearest = (0..4)
            .min_by(|&i, &j| {
                let di = (px[corners[i]] - px[a]).norm_squared();
                let dj = (px[corners[j]] - px[a]).norm_squared();
                di.total_cmp(&dj)
            })
            .unwrap_or(0);
        return Some([
            a,
            corners[nearest],
            corners[(nearest + 1) % 4],
            corners[(nearest + 2) % 4],
            corners[(nearest + 3) % 4],
        ]);
    }
    None
}

/// Homography from four target-plane points to four image points (here normalised
/// coordinates), h33 = 1. `None` when degenerate.
pub fn homography4(from: &[Vector2<f64>; 4], to: &[Vector2<f64>; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let (x, y) = (from[k].x, from[k].y);
        let (u, v) = (to[k].x, to[k].y);
        let r = 2 * k;
        a.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    if h.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(Matrix3::new(
        h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0,
    ))
}

/// Checks one labelled set; returns the predicted light's residual in pixels, the rigid
/// pose fit and the light cut by the image border, if one is, when the set is
/// plausible. The light the other four predict is A, or the cut light: its centroid is
/// pulled inwards by up to its radius, so it only has to lie that much nearer, and the
/// pose is fitted to the four whole lights. The cheap projective checks run first; the
/// pose fit (whose residual sees every light, where A's prediction barely depends on
/// the far corners) last.
pub fn check(
    blobs: &[&Blob; 5],
    normalized: &[Vector2<f64>; 5],
    camera: &Camera,
    target: &Target,
    opt: &LayoutOptions,
) -> Option<(f64, PnpFit, Option<usize>)> {
    let cut = match blobs.iter().filter(|b| b.at_border).count() {
        0 => None,
        1 => blobs.iter().position(|b| b.at_border),
        _ => return None,
    };
    let odd = cut.unwrap_or(0);
    let whole: Vec<usize> = (0..5).filter(|&k| k != odd).collect();
    let world = target.light_positions();
    let from: [Vector2<f64>; 4] = std::array::from_fn(|i| world[whole[i]]);
    let to: [Vector2<f64>; 4] = std::array::from_fn(|i| normalized[whole[i]]);
    let h = homography4(&from, &to)?;
    let f = 0.5 * (camera.focal().0 + camera.focal().1);
    // In front of the camera: every light's homogeneous depth positive.
    let mut w = [0.0; 5];
    for (k, p) in world.iter().enumerate() {
        w[k] = (h * Vector3::new(p.x, p.y, 1.0)).z;
        if w[k].is_nan() || w[k] <= 1e-9 {
            return None;
        }
    }
    // Rigid plane: H ~ [r1 r2 t], so its first two columns have equal norms and are orthogonal.
    let (h1, h2) = (h.column(0).into_owned(), h.column(1).into_owned());
    let (n1, n2) = (h1.norm(), h2.norm());
    if !(n1 > 0.0 && n2 > 0.0) {
        return None;
    }
    if (n1 / n2 - 1.0).abs() > opt.max_anisotropy || (h1.dot(&h2) / (n1 * n2)).abs() > opt.max_skew
    {
        return None;
    }
    // Light radius each light should show at its depth (lambda = mean column norm).
    let lambda = 0.5 * (n1 + n2);
    let expected: [f64; 5] = std::array::from_fn(|k| f * target.lights.radius * lambda / w[k]);
    // The odd light where the other four put it.
    let pa = h * Vector3::new(world[odd].x, world[odd].y, 1.0);
    let predicted = Vector2::new(pa.x / pa.z, pa.y / pa.z);
    let a_res = (predicted - normalized[odd]).norm() * f;
    let span = blobs
        .iter()
        .flat_map(|p| blobs.iter().map(move |q| (p.centre - q.centre).norm()))
        .fold(0.0, f64::max);
    let pulled = if cut.is_some() { expected[odd] } else { 0.0 };
    if a_res > opt.a_residual_px + opt.a_residual_rel * span + pulled {
        return None;
    }
    // Blob sizes against the light radius (a cut light has lost part of its area).
    for &k in &whole {
        let ratio = blobs[k].equivalent_radius() / (expected[k] + opt.blur_px);
        if ratio < opt.size_ratio.0 || ratio > opt.size_ratio.1 {
            return None;
        }
    }
    let trusted = if cut.is_some() {
        &whole[..]
    } else {
        &[0, 1, 2, 3, 4][..]
    };
    let world: Vec<Vector2<f64>> = trusted.iter().map(|&k| world[k]).collect();
    let pixels: Vec<Point2<f64>> = trusted.iter().map(|&k| blobs[k].centre).collect();
    let fit = solve_planar(camera, &world, &pixels)?;
    if !(fit.rms_px <= opt.max_rms_px && fit.max_px <= opt.max_residual_px) {
        return None;
    }
    Some((a_res, fit, cut))
}

/// Tries every five-blob combination of the strongest candidates.
pub fn search(blobs: &[Blob], camera: &Camera, target: &Target, opt: &LayoutOptions) -> Search {
    let n = blobs.len().min(opt.max_candidates);
    let normalized: Vec<Vector2<f64>> = blobs[..n]
        .iter()
        .map(|b| camera.pixel_to_normalized(b.centre))
        .collect();
    let mut found: Option<Match> = None;
    let mut count = 0;
    for_each_combination(n, |c| {
        let px = c.map(|i| blobs[i].centre);
        let Some(order) = label(&px) else {
            return;
        };
        let idx = order.map(|k| c[k]);
        let set = idx.map(|i| &blobs[i]);
        let norm = idx.map(|i| normalized[i]);
        if let Some((res, fit, cut)) = check(&set, &norm, camera, target, opt) {
            count += 1;
            if found.is_none_or(|m| fit.rms_px < m.fit.rms_px) {
                found = Some(Match {
                    index: idx,
                    a_residual_px: res,
                    fit,
                    cut,
                });
            }
        }
    });
    match (count, found) {
        (0, _) | (_, None) => Search::None,
        (1, Some(m)) => Search::Found(m),
        _ => Search::Ambiguous,
    }
}

/// Calls `f` with every 5-subset of 0..n (in increasing index order).
fn for_each_combination(n: usize, mut f: impl FnMut([usize; 5])) {
    if n < 5 {
        return;
    }
    let mut c = [0, 1, 2, 3, 4];
    loop {
        f(c);
        // Advance the rightmost index that can still move.
        let mut k = 5;
        while k > 0 {
            k -= 1;
            if c[k] < n - 5 + k {
                c[k] += 1;
                for j in k + 1..5 {
                    c[j] = c[j - 1] + 1;
                }
                break;
            }
            if k == 0 {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn combinations_are_all_visited_once() {
        let mut seen = std::collections::HashSet::new();
        for_each_combination(8, |c| {
            assert!(c.windows(2).all(|w| w[0] < w[1]) && c[4] < 8);
            assert!(seen.insert(c));
        });
        assert_eq!(seen.len(), 56);
        let mut n = 0;
        for_each_combination(5, |_| n += 1);
        assert_eq!(n, 1);
        for_each_combination(4, |_| panic!("no 5-subset of 4"));
    }

    #[test]
    fn labels_the_conventions_level_view() {
        // Level pinhole image of CONVENTIONS, shuffled: E, A, C, B, D.
        let px = [
            Point2::new(444.1, 362.2),
            Point2::new(295.3, 318.5),
            Point2::new(255.9, 117.8),
            Point2::new(255.9, 362.2),
            Point2::new(444.1, 117.8),
        ];
        assert_eq!(label(&px), Some([1, 3, 2, 4, 0]));
        // A square with its fifth point outside: no label.
        let out = [
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 0.0),
            Point2::new(10.0, 10.0),
            Point2::new(0.0, 10.0),
            Point2::new(20.0, 5.0),
        ];
        assert_eq!(label(&out), None);
    }
}
