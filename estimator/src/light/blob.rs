//! Red blobs: a coarse seed scan and the full-resolution measurement of each blob
//! (area, shape, intensity-weighted centroid).
//!
//! Redness is measured after the frame's own white balance ([`Balance`]), so a colour
//! cast moves the balance, not the lights: a light is a pixel whose balanced red
//! exceeds both balanced green and blue by a margin.
//! The seed scan looks at every third row and column (a ninth of the pixels), which
//! still hits any light bigger than three pixels; each blob is then measured at full
//! resolution in a small window, with a threshold relative to its own peak and
//! surroundings so that blur and exposure do not bias the centroid.

pub use super::balance::Balance;
use crate::image::RgbImage;
use nalgebra::Point2;

/// Seed grid step, pixels: every third row and column. The smallest light of the
/// envelope (0.9 m away, 30 degrees of tilt) is over 4 px across above the seed
/// threshold, so it always holds a seed; a ninth of the pixels are looked at.
pub const STEP: usize = 3;

/// Thresholds of the blob stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlobOptions {
    /// Balanced redness a seed pixel must reach.
    pub seed_redness: i32,
    /// Fraction of (peak - background) above the background where a blob's extent ends.
    pub edge_fraction: f64,
    /// Smallest blob area at full resolution, pixels (snow and hot pixels are smaller).
    pub min_area: usize,
    /// Largest blob area, pixels.
    pub max_area: usize,
    /// Largest ratio of the blob's principal axes (lights are near-round ellipses).
    pub max_elongation: f64,
    /// At most this many seed clusters are measured (the largest first; measuring a
    /// speck costs little, so this only bounds pathological frames).
    pub max_blobs: usize,
}

impl Default for BlobOptions {
    fn default() -> Self {
        BlobOptions {
            seed_redness: 60,
            edge_fraction: 0.3,
            min_area: 5,
            max_area: 20_000,
            max_elongation: 3.0,
            max_blobs: 256,
        }
    }
}

/// One measured red blob.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// Intensity-weighted centroid, distorted pixel coordinates (pixel centres at integers).
    pub centre: Point2<f64>,
    /// Pixels above the blob's edge threshold.
    pub area: usize,
    /// Peak balanced redness above the local background.
    pub contrast: f64,
    /// Ratio of the principal axes of the blob (1 for a disc).
    pub elongation: f64,
    /// The blob touches the image border: it may be cut, its centroid is not trusted.
    pub at_border: bool,
}

impl Blob {
    /// Radius of the disc of the same area, pixels.
    pub fn equivalent_radius(&self) -> f64 {
        (self.area as f64 / std::f64::consts::PI).sqrt()
    }
}

/// Reusable buffers of the blob stage (no allocation per frame once warm).
#[derive(Debug, Default, Clone)]
pub struct BlobScanner {
    seeds: Vec<u8>,
    seed_list: Vec<u32>,
    lut: Lut,
    stack: Vec<(u32, u32)>,
    window: Vec<i32>,
    mark: Vec<bool>,
}

/// Per-channel look-up tables of the seed test (red, green, blue; 256 entries each).
#[derive(Debug, Clone)]
struct Lut(Box<[i32; 768]>);

impl Default for Lut {
    fn default() -> Self {
        Lut(Box::new([0; 768]))
    }
}

impl std::ops::Deref for Lut {
    type Target = [i32; 768];
    fn deref(&self) -> &[i32; 768] {
        &self.0
    }
}

impl std::ops::DerefMut for Lut {
    fn deref_mut(&mut self) -> &mut [i32; 768] {
        &mut self.0
    }
}

/// A cluster of seed pixels on the seed grid.
#[derive(Debug, Clone, Copy)]
struct Seed {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
    peak: i32,
    /// Seed pixels in the cluster.
    seeds: usize,
}

impl BlobScanner {
    /// Finds and measures the red blobs of a frame. Blobs failing the area or shape
    /// checks are dropped; the rest are returned strongest first.
    pub fn scan(&mut self, image: &RgbImage, balance: &Balance, opt: &BlobOptions) -> Vec<Blob> {
        let seeds = self.seed_clusters(image, balance, opt);
        let mut blobs = Vec::with_capacity(seeds.len());
        for s in seeds.iter().take(opt.max_blobs) {
            if let Some(b) = self.measure(image, balance, opt, s) {
                // Two seed clusters of one blob (a ragged edge) measure the same blob.
                if !blobs
                    .iter()
                    .any(|o: &Blob| (o.centre - b.centre).norm() < 1.0)
                {
                    blobs.push(b);
                }
            }
        }
        // Strongest first, where strength also counts size: specks of coloured noise
        // can be as red as a light but are much smaller, and must not crowd the real
        // lights out of the bounded candidate list.
        let strength = |b: &Blob| b.contrast * (b.area.min(400) as f64).sqrt();
        blobs.sort_by(|a, b| strength(b).total_cmp(&strength(a)));
        blobs
    }

    /// Seed pixels on every third row and column, grouped 8-connected on that grid.
    fn seed_clusters(
        &mut self,
        image: &RgbImage,
        balance: &Balance,
        opt: &BlobOptions,
    ) -> Vec<Seed> {
        let (gw, gh) = (image.width().div_ceil(STEP), image.height().div_ceil(STEP));
        self.seeds.clear();
        self.seeds.resize(gw * gh, 0);
        self.seed_list.clear();
        // Redness >= threshold as table look-ups: r*gr - thr*256 >= max(g*gg, b*gb).
        let thr = opt.seed_redness.max(1) << 8;
        for v in 0..256 {
            self.lut[v] = v as i32 * balance.gains[0] as i32 - thr;
            self.lut[256 + v] = v as i32 * balance.gains[1] as i32;
            self.lut[512 + v] = v as i32 * balance.gains[2] as i32;
        }
        let (lr, rest) = self.lut.split_at(256);
        let (lg, lb) = rest.split_at(256);
        for gy in 0..gh {
            let row = image.row(STEP * gy);
            let base = (gy * gw) as u32;
            for (gx, px) in row.chunks(3 * STEP).enumerate() {
                let r = lr[px[0] as usize];
                let other = lg[px[1] as usize].max(lb[px[2] as usize]);
                if r >= other {
                    self.seed_list.push(base + gx as u32);
                }
            }
        }
        for &i in &self.seed_list {
            self.seeds[i as usize] = 1;
        }
        let mut clusters = Vec::new();
        for k in 0..self.seed_list.len() {
            let start = self.seed_list[k] as usize;
            if self.seeds[start] != 1 {
                continue;
            }
            self.seeds[start] = 2;
            let (sx, sy) = (start % gw, start / gw);
            let mut c = Seed {
                x0: sx,
                y0: sy,
                x1: sx,
                y1: sy,
                peak: 0,
                seeds: 0,
            };
            self.stack.clear();
            self.stack.push((sx as u32, sy as u32));
            while let Some((x, y)) = self.stack.pop() {
                let (x, y) = (x as usize, y as usize);
                c.x0 = c.x0.min(x);
                c.x1 = c.x1.max(x);
                c.y0 = c.y0.min(y);
                c.y1 = c.y1.max(y);
                let r = balance.redness(&image.row(STEP * y)[3 * STEP * x..3 * STEP * x + 3]);
                c.peak = c.peak.max(r);
                c.seeds += 1;
                for ny in y.saturating_sub(1)..=(y + 1).min(gh - 1) {
                    for nx in x.saturating_sub(1)..=(x + 1).min(gw - 1) {
                        let i = ny * gw + nx;
                        if self.seeds[i] == 1 {
                            self.seeds[i] = 2;
                            self.stack.push((nx as u32, ny as u32));
                        }
                    }
                }
            }
            clusters.push(c);
        }
        clusters.sort_by_key(|c| std::cmp::Reverse((c.seeds, c.peak)));
        clusters
    }

    /// Measures one blob at full resolution in a window around its seed cluster.
    fn measure(
        &mut self,
        image: &RgbImage,
        balance: &Balance,
        opt: &BlobOptions,
        s: &Seed,
    ) -> Option<Blob> {
        let (w, h) = (image.width(), image.height());
        let span = (s.x1 - s.x0).max(s.y1 - s.y0) * STEP;
        let margin = 5 + span / 2;
        let x0 = (STEP * s.x0).saturating_sub(margin);
        let y0 = (STEP * s.y0).saturating_sub(margin);
        let x1 = (STEP * s.x1 + margin).min(w - 1);
        let y1 = (STEP * s.y1 + margin).min(h - 1);
        let (ww, wh) = (x1 - x0 + 1, y1 - y0 + 1);
        if ww * wh > 4 * opt.max_area + 10_000 {
            return None;
        }
        self.window.clear();
        self.window.reserve(ww * wh);
        for y in y0..=y1 {
            let row = &image.row(y)[3 * x0..3 * (x1 + 1)];
            self.window
                .extend(row.chunks_exact(3).map(|px| balance.redness(px)));
        }
        // Background: the mean of the window's border ring (the board around a light).
        let mut ring = 0i64;
        let mut ring_n = 0i64;
        for yy in 0..wh {
            for xx in 0..ww {
                if yy == 0 || xx == 0 || yy == wh - 1 || xx == ww - 1 {
                    ring += self.window[yy * ww + xx] as i64;
                    ring_n += 1;
                }
            }
        }
        let bg = (ring as f64 / ring_n.max(1) as f64).max(0.0);
        // The peak of this blob: the brightest pixel within the seed cluster's cells (not
        // of the whole window, which may hold a brighter speck or another blob).
        let (cx0, cy0) = (STEP * s.x0 - x0, STEP * s.y0 - y0);
        let (cx1, cy1) = (
            (STEP * s.x1 + STEP - 1 - x0).min(ww - 1),
            (STEP * s.y1 + STEP - 1 - y0).min(wh - 1),
        );
        let (mut peak_i, mut peak) = (cy0 * ww + cx0, i32::MIN);
        for yy in cy0..=cy1 {
            for xx in cx0..=cx1 {
                let v = self.window[yy * ww + xx];
                if v > peak {
                    (peak_i, peak) = (yy * ww + xx, v);
                }
            }
        }
        let contrast = peak as f64 - bg;
        if contrast < opt.seed_redness as f64 * 0.5 {
            return None;
        }
        let geo = Window {
            origin: (x0, y0),
            size: (ww, wh),
            image: (w, h),
        };
        let start = (peak_i % ww, peak_i / ww);
        let thr = bg + opt.edge_fraction * contrast;
        let fill = self.fill(&geo, start, thr, opt.max_area)?;
        let mut centre = Point2::new(fill.sx / fill.sw.max(1e-12), fill.sy / fill.sw.max(1e-12));
        let mut at_border = fill.at_border;
        // A light reaching the image border has lost part of itself on that side, which
        // pulls the plain centroid inwards. Keep only a band symmetric about the centre
        // on the cut axis (as far from the centre as the border is) and iterate: the band
        // is symmetric about the true centre at the fixed point. When the band would be
        // narrower than most of the light, the light is cut and not trusted.
        if fill.at_border && fill.sw > 0.0 {
            match self.symmetric_centroid(&geo, thr, centre, &fill) {
                Some(c) => {
                    centre = c;
                    at_border = false;
                }
                None => at_border = true,
            }
        }
        // A blob reaching its window's edge (not the image's) spreads beyond what the
        // seed promised: a large red area, not a light.
        if fill.touches_window && !fill.at_border {
            return None;
        }
        if fill.area < opt.min_area || fill.sw <= 0.0 {
            return None;
        }
        let elongation = elongation(fill.area as f64, fill.sum, fill.sq);
        if elongation > opt.max_elongation {
            return None;
        }
        Some(Blob {
            centre,
            area: fill.area,
            contrast,
            elongation,
            at_border,
        })
    }

    /// Centroid of the filled blob restricted to a band symmetric about the centre on
    /// each axis where the blob touches the image border; `None` when the band must be
    /// narrower than 0.8 of the blob's extent on the far side (the light is cut).
    fn symmetric_centroid(
        &self,
        g: &Window,
        thr: f64,
        mut c: Point2<f64>,
        fill: &Fill,
    ) -> Option<Point2<f64>> {
        let (ww, wh) = g.size;
        let (x0, y0) = g.origin;
        let (w, h) = (g.image.0 as f64, g.image.1 as f64);
        let (lo, hi) = (fill.lo, fill.hi);
        let cut_x = lo[0] == 0.0 || hi[0] == w - 1.0;
        let cut_y = lo[1] == 0.0 || hi[1] == h - 1.0;
        for _ in 0..6 {
            // Half-widths: distance from the centre to the border's outer edge.
            let half = |v: f64, size: f64, cut: bool| {
                if cut {
                    (v + 0.5).min(size - 0.5 - v)
                } else {
                    f64::INFINITY
                }
            };
            let (hx, hy) = (half(c.x, w, cut_x), half(c.y, h, cut_y));
            let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for yy in 0..wh {
                for xx in 0..ww {
                    let i = yy * ww + xx;
                    if !self.mark[i] {
                        continue;
                    }
                    let (fx, fy) = ((x0 + xx) as f64, (y0 + yy) as f64);
                    if (fx - c.x).abs() > hx || (fy - c.y).abs() > hy {
                        continue;
                    }
                    let wgt = self.window[i] as f64 - thr;
                    sw += wgt;
                    sx += wgt * fx;
                    sy += wgt * fy;
                }
            }
            if sw <= 0.0 {
                return None;
            }
            c = Point2::new(sx / sw, sy / sw);
        }
        // The band must still hold most of the light: compare its half-width with the
        // blob's extent on the side away from the border.
        let far_side = |v: f64, l: f64, u: f64, size: f64| {
            if l == 0.0 {
                u + 0.5 - v
            } else if u == size - 1.0 {
                v - l + 0.5
            } else {
                0.0
            }
        };
        let half_x = (c.x + 0.5).min(w - 0.5 - c.x);
        let half_y = (c.y + 0.5).min(h - 0.5 - c.y);
        if cut_x && half_x < 0.8 * far_side(c.x, lo[0], hi[0], w) {
            return None;
        }
        if cut_y && half_y < 0.8 * far_side(c.y, lo[1], hi[1], h) {
            return None;
        }
        Some(c)
    }

    /// Flood fill (4-connected) of the window from `start` over values above `thr`:
    /// the blob, not its neighbours. Weights are the values above the threshold.
    fn fill(
        &mut self,
        g: &Window,
        start: (usize, usize),
        thr: f64,
        max_area: usize,
    ) -> Option<Fill> {
        let (ww, wh) = g.size;
        let (x0, y0) = g.origin;
        let (w, h) = g.image;
        self.mark.clear();
        self.mark.resize(ww * wh, false);
        self.stack.clear();
        self.stack.push((start.0 as u32, start.1 as u32));
        self.mark[start.1 * ww + start.0] = true;
        let mut f = Fill {
            lo: [f64::INFINITY; 2],
            hi: [f64::NEG_INFINITY; 2],
            ..Fill::default()
        };
        while let Some((x, y)) = self.stack.pop() {
            let (x, y) = (x as usize, y as usize);
            let v = self.window[y * ww + x] as f64;
            let wgt = v - thr;
            f.area += 1;
            if f.area > max_area {
                return None;
            }
            let (fx, fy) = ((x0 + x) as f64, (y0 + y) as f64);
            f.sw += wgt;
            f.sx += wgt * fx;
            f.sy += wgt * fy;
            f.sum[0] += fx;
            f.sum[1] += fy;
            f.sq[0] += fx * fx;
            f.sq[1] += fy * fy;
            f.sq[2] += fx * fy;
            f.lo = [f.lo[0].min(fx), f.lo[1].min(fy)];
            f.hi = [f.hi[0].max(fx), f.hi[1].max(fy)];
            if x == 0 || y == 0 || x == ww - 1 || y == wh - 1 {
                f.touches_window = true;
            }
            if x0 + x == 0 || y0 + y == 0 || x0 + x == w - 1 || y0 + y == h - 1 {
                f.at_border = true;
            }
            let mut visit = |nx: usize, ny: usize, st: &mut Vec<(u32, u32)>| {
                let i = ny * ww + nx;
                if !self.mark[i] && self.window[i] as f64 > thr {
                    self.mark[i] = true;
                    st.push((nx as u32, ny as u32));
                }
            };
            if x > 0 {
                visit(x - 1, y, &mut self.stack);
            }
            if x + 1 < ww {
                visit(x + 1, y, &mut self.stack);
            }
            if y > 0 {
                visit(x, y - 1, &mut self.stack);
            }
            if y + 1 < wh {
                visit(x, y + 1, &mut self.stack);
            }
        }
        Some(f)
    }
}

/// Where a measurement window sits: origin and size in the image, and the image size.
struct Window {
    origin: (usize, usize),
    size: (usize, usize),
    image: (usize, usize),
}

/// Sums over one flood fill.
#[derive(Debug, Default)]
struct Fill {
    area: usize,
    /// Weighted sums (weights: value above threshold).
    sw: f64,
    sx: f64,
    sy: f64,
    /// Unweighted sums of coordinates and of their squares / cross product (shape).
    sum: [f64; 2],
    sq: [f64; 3],
    /// Bounding box of the blob's pixels.
    lo: [f64; 2],
    hi: [f64; 2],
    touches_window: bool,
    at_border: bool,
}

/// Ratio of the principal axes of a pixel set from its moments (count, sums, sums of
/// squares and cross products): the square root of the covariance eigenvalue ratio.
fn elongation(n: f64, sum: [f64; 2], sq: [f64; 3]) -> f64 {
    let (mx, my) = (sum[0] / n, sum[1] / n);
    // Add the variance of a uniform pixel (1/12) so a single row is not infinitely thin.
    let a = sq[0] / n - mx * mx + 1.0 / 12.0;
    let c = sq[1] / n - my * my + 1.0 / 12.0;
    let b = sq[2] / n - mx * my;
    let half_tr = (a + c) / 2.0;
    let disc = ((a - c) * (a - c) / 4.0 + b * b).sqrt();
    let l1 = half_tr + disc;
    let l2 = (half_tr - disc).max(1e-12);
    (l1 / l2).sqrt()
}
