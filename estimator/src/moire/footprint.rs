//! Where a strip lies in the image: its outline projected through the lens, as the
//! span of block columns to visit on each block row. The exact inside test is done per
//! block afterwards; this only keeps the per-frame work to the strip's own pixels.

use super::model::StripModel;
use super::rays::RayTable;
use crate::camera::Camera;
use crate::pose::Pose;
use nalgebra::{Point2, Vector3};
use std::ops::Range;

/// Points per outline edge: enough to follow the lens distortion's curvature.
const PER_EDGE: usize = 6;

/// Block-row spans covering a strip's outline.
#[derive(Debug, Clone)]
pub struct Footprint {
    first_row: usize,
    spans: Vec<Range<usize>>,
}

impl Footprint {
    /// The strip, shrunk by `margin`, seen from `pose`. `None` when part of it is behind
    /// the camera or it misses the image entirely.
    pub fn of_strip(
        camera: &Camera,
        table: &RayTable,
        pose: &Pose,
        strip: &StripModel,
        margin: f64,
    ) -> Option<Footprint> {
        let (a0, a1) = (strip.start + margin, strip.end - margin);
        let (c0, c1) = (strip.band[0] + margin, strip.band[1] - margin);
        let corners = [(a0, c0), (a1, c0), (a1, c1), (a0, c1)];
        let block = table.block() as f64;
        let half = (block - 1.0) / 2.0;
        let mut poly: Vec<Point2<f64>> = Vec::with_capacity(4 * PER_EDGE);
        for e in 0..4 {
            let (p, q) = (corners[e], corners[(e + 1) % 4]);
            for i in 0..PER_EDGE {
                let f = i as f64 / PER_EDGE as f64;
                let t = strip.point(p.0 + f * (q.0 - p.0), p.1 + f * (q.1 - p.1));
                let cam = pose.target_to_camera(&Vector3::new(t.x, t.y, 0.0));
                // Far outside the field of view the distortion polynomial folds back.
                if cam.z <= 0.0 || (cam.x / cam.z).abs() > 3.0 || (cam.y / cam.z).abs() > 3.0 {
                    return None;
                }
                let px = camera.project(&cam)?;
                poly.push(Point2::new((px.x - half) / block, (px.y - half) / block));
            }
        }
        let ymin = poly.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let ymax = poly.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let rows = table.rows() as f64;
        let cols = table.cols() as f64;
        let first = (ymin.floor() - 1.0).max(0.0);
        let last = (ymax.ceil() + 1.0).min(rows - 1.0);
        if !(first <= last) {
            return None;
        }
        let mut spans = Vec::with_capacity((last - first) as usize + 1);
        let mut y = first;
        while y <= last {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..poly.len() {
                let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                // Rows within a block of an edge count: the slack covers the block size.
                let (ylo, yhi) = (p.y.min(q.y) - 1.0, p.y.max(q.y) + 1.0);
                if y < ylo || y > yhi {
                    continue;
                }
                let x = if (q.y - p.y).abs() < 1e-9 {
                    lo = lo.min(p.x.min(q.x));
                    hi = hi.max(p.x.max(q.x));
                    continue;
                } else {
                    let f = ((y - p.y) / (q.y - p.y)).clamp(0.0, 1.0);
                    p.x + f * (q.x - p.x)
                };
                lo = lo.min(x);
                hi = hi.max(x);
            }
            let lo = (lo.floor() - 1.0).max(0.0);
            let hi = (hi.ceil() + 2.0).min(cols);
            spans.push(if lo < hi {
                lo as usize..hi as usize
            } else {
                0..0
            });
            y += 1.0;
        }
        Some(Footprint {
            first_row: first as usize,
            spans,
        })
    }

    /// (block row, block column span) pairs.
    pub fn rows(&self) -> impl Iterator<Item = (usize, Range<usize>)> + '_ {
        self.spans
            .iter()
            .enumerate()
            .map(move |(i, s)| (self.first_row + i, s.clone()))
    }
}
