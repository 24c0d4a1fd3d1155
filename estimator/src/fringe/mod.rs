//! Fringes: where each grating strip is in the image, and the phase of its moire.
//!
//! The strips are sampled in *target* coordinates: a grid of points over the strip
//! (along its axis, and across its band) is mapped to distorted pixels by a
//! [`PlaneMap`] (a pose, or the lights' homography) and read with bilinear
//! interpolation. That makes the sampling independent of where the strip lies in the
//! image and of perspective or lens distortion, and puts every sample at a known target
//! point, where [`StripPhase`] says what the moire phase should be. Each column across
//! the band is averaged (the rulings run across it, so the brightness is constant
//! along a column, as in the thesis's "green box"), then the single-bin fit of
//! [`fit::fit_phase`] at the known phase progression gives the phase at the strip's
//! start (the thesis's eq. 2.15), its amplitude and how well it is known.
//!
//! - [`model`]: the exact moire phase of a strip as a function of the camera position.
//! - [`fit`]: the leakage-free single-bin DFT (least squares on cos/sin).

pub mod fit;
pub mod model;

pub use fit::{fit_phase, PhaseFit};
pub use model::StripPhase;

use crate::camera::Camera;
use crate::estimate::Reason;
use crate::image::RgbImage;
use crate::pose::Pose;
use nalgebra::{Point2, Vector2, Vector3};

/// Maps a point of the target's top layer (Z = 0) to a distorted pixel.
pub trait PlaneMap {
    /// `None` when the point is behind the camera or cannot be mapped.
    fn to_pixel(&self, p: Vector2<f64>) -> Option<Point2<f64>>;
}

/// The plane seen through a camera at a pose.
#[derive(Debug, Clone, Copy)]
pub struct PoseMap<'a> {
    pub camera: &'a Camera,
    pub pose: &'a Pose,
}

impl PlaneMap for PoseMap<'_> {
    fn to_pixel(&self, p: Vector2<f64>) -> Option<Point2<f64>> {
        let q = self.pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0));
        self.camera.project(&q)
    }
}

/// How densely and where a strip is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampling {
    /// Fraction of the strip length left out at each end (blurred edges).
    pub along_inset: f64,
    /// Central fraction of the band sampled across (its edges are blurred too).
    pub across_fraction: f64,
    /// Largest spacing of the samples inside a ruling period, pixels.
    pub max_step_px: f64,
    /// Bounds on the samples per ruling period along the strip.
    pub min_per_period: usize,
    pub max_per_period: usize,
    /// Samples averaged across the band: about one every 1.5 pixels, within these bounds.
    pub min_rows: usize,
    pub max_rows: usize,
    /// Least fraction of the strip's periods that must lie inside the image.
    pub min_visible: f64,
    /// Samples closer than this to the image border are not used, pixels.
    pub border_px: f64,
}

impl Default for Sampling {
    fn default() -> Sampling {
        Sampling {
            along_inset: 0.02,
            across_fraction: 0.6,
            max_step_px: 1.0,
            min_per_period: 2,
            max_per_period: 16,
            min_rows: 3,
            max_rows: 5,
            min_visible: 0.7,
            border_px: 1.0,
        }
    }
}

/// The brightness profile along one strip: one value per ruling period, the mean grey
/// level (sum of R, G, B) over that period's cell of the strip, at the cell's centre
/// (target metres along the strip's axis).
///
/// Why whole ruling periods: a pixel sees the top ruling times the bottom one. Averaged
/// over exactly one period L of the top ruling (and across the band, along the lines),
/// the printed carrier and its harmonics cancel whatever the sampling phase, leaving the
/// moire brightness (the triangle function of the phase) plus noise. Without it the
/// coarse strips' 5 mm rulings (~6 px) dominate the residual and hide how good or weak
/// the fringe is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StripProfile {
    pub along: Vec<f64>,
    pub value: Vec<f64>,
    /// The across coordinate of the band centre.
    pub across: f64,
    /// Cells planned (visible or not).
    pub planned: usize,
    /// Samples read per cell.
    pub per_cell: usize,
    /// Scratch: per-cell sums and whether every sample of the cell was in the image.
    sums: Vec<f64>,
    valid: Vec<bool>,
}

impl StripProfile {
    /// Fraction of the planned cells that were inside the image.
    pub fn visible_fraction(&self) -> f64 {
        if self.planned == 0 {
            0.0
        } else {
            self.along.len() as f64 / self.planned as f64
        }
    }
}

/// Samples a strip into `out` (buffers reused). `Err(OutOfView)` when too little of it
/// is inside the image or it spans fewer than 8 ruling periods.
pub fn sample_strip(
    image: &RgbImage,
    map: &impl PlaneMap,
    strip: &StripPhase,
    opt: &Sampling,
    out: &mut StripProfile,
) -> Result<(), Reason> {
    out.along.clear();
    out.value.clear();
    out.across = strip.band_centre();
    out.planned = 0;
    out.per_cell = 0;
    let length = strip.end - strip.start;
    let a0 = strip.start + opt.along_inset * length;
    let a1 = strip.end - opt.along_inset * length;
    let half = 0.5 * opt.across_fraction * (strip.band[1] - strip.band[0]);
    let bc = strip.band_centre();
    let px = |along: f64, across: f64| map.to_pixel(strip.point(along, across));
    // Size of the strip in the image, from its centre line and its band at mid-length.
    let mid = 0.5 * (a0 + a1);
    let span = |p: Option<Point2<f64>>, q: Option<Point2<f64>>| match (p, q) {
        (Some(p), Some(q)) => Some((p - q).norm()),
        _ => None,
    };
    let (Some(len_px), Some(band_px)) = (
        span(px(a0, bc), px(a1, bc)),
        span(px(mid, bc - half), px(mid, bc + half)),
    ) else {
        return Err(Reason::OutOfView);
    };
    if !(len_px > 1.0 && band_px.is_finite()) {
        return Err(Reason::OutOfView);
    }
    let period = strip.wavelength;
    let cells = ((a1 - a0) / period).floor() as usize;
    if cells < 8 {
        return Err(Reason::OutOfView);
    }
    let period_px = period * len_px / (a1 - a0);
    let per = ((period_px / opt.max_step_px).ceil() as usize)
        .clamp(opt.min_per_period, opt.max_per_period);
    let rows = ((band_px / 1.5).round() as usize).clamp(opt.min_rows, opt.max_rows);
    out.planned = cells;
    out.per_cell = per * rows;
    let first = a0 + 0.5 * ((a1 - a0) - cells as f64 * period);
    let (w, h) = (image.width() as f64, image.height() as f64);
    let m = opt.border_px;
    let inside = |p: &Point2<f64>| p.x >= m && p.y >= m && p.x <= w - 1.0 - m && p.y <= h - 1.0 - m;
    // Rows outer, cells inner: only the cell boundaries go through the plane map (a
    // homography or pose, and the lens distortion); inside a cell of one ruling period
    // (at most a few millimetres) the map is linear to far below a hundredth of a pixel,
    // so the samples between are interpolated.
    out.sums.clear();
    out.sums.resize(cells, 0.0);
    out.valid.clear();
    out.valid.resize(cells, true);
    for i in 0..rows {
        let across = if rows > 1 {
            bc - half + 2.0 * half * i as f64 / (rows - 1) as f64
        } else {
            bc
        };
        let mut left = px(first, across);
        for j in 0..cells {
            let right = px(first + (j + 1) as f64 * period, across);
            let (Some(l), Some(r)) = (left, right) else {
                out.valid[j] = false;
                left = right;
                continue;
            };
            if !out.valid[j] || !inside(&l) || !inside(&r) {
                out.valid[j] = false;
                left = right;
                continue;
            }
            let d = (r - l) / per as f64;
            let mut sum = 0.0;
            for k in 0..per {
                let p = l + d * (k as f64 + 0.5);
                match image.grey_bilinear(p.x, p.y) {
                    Some(g) => sum += g,
                    None => {
                        out.valid[j] = false;
                        break;
                    }
                }
            }
            out.sums[j] += sum;
            left = right;
        }
    }
    let norm = 1.0 / (per * rows) as f64;
    for j in 0..cells {
        if out.valid[j] {
            out.along.push(first + (j as f64 + 0.5) * period);
            out.value.push(out.sums[j] * norm);
        }
    }
    if out.visible_fraction() < opt.min_visible {
        return Err(Reason::OutOfView);
    }
    Ok(())
}

/// A strip's measured fringe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fringe {
    /// The fit; `fit.phase` is the phase at the strip's start (band centre), wrapped.
    pub fit: PhaseFit,
    /// The camera position the phase progression was computed for.
    pub assumed_camera: Vector3<f64>,
    /// Fraction of the strip inside the image.
    pub visible: f64,
}

impl Fringe {
    /// Wrapped phase at the strip start, the reference point of eq. 2.16.
    pub fn start_phase(&self) -> f64 {
        self.fit.phase
    }

    /// Phase (continuing the start phase, not wrapped) at another point of the strip, by
    /// the model's progression from the start for the assumed camera position.
    pub fn phase_at(&self, strip: &StripPhase, along: f64, across: f64) -> f64 {
        let c = &self.assumed_camera;
        self.fit.phase + strip.phase(c, along, across) - strip.start_phase(c)
    }
}

/// Fits the fringe of a sampled profile for a camera assumed at `camera` (only its
/// height matters to first order: it sets the on-target period). `None` when the fit is
/// degenerate (too few columns, or far less than a period).
pub fn measure(
    profile: &StripProfile,
    strip: &StripPhase,
    camera: &Vector3<f64>,
    trend: bool,
    theta: &mut Vec<f64>,
) -> Option<Fringe> {
    let p0 = strip.start_phase(camera);
    theta.clear();
    theta.extend(
        profile
            .along
            .iter()
            .map(|&a| strip.phase(camera, a, profile.across) - p0),
    );
    let fit = fit_phase(theta, &profile.value, trend)?;
    Some(Fringe {
        fit,
        assumed_camera: *camera,
        visible: profile.visible_fraction(),
    })
}

/// Thresholds below which a fringe is too weak to give a phase (snow, blur, a colour
/// cast, a strip half in shadow).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quality {
    /// Least amplitude over mean brightness.
    pub min_contrast: f64,
    /// Least amplitude over residual RMS.
    pub min_snr: f64,
    /// Largest one-sigma phase uncertainty, radians.
    pub max_phase_sigma: f64,
}

/// Defaults: good fringes have contrast 0.3-0.55 and SNR 2-10, the residual being the
/// triangle's harmonics and, near some heights, the fine ruling aliased by the pixel
/// grid (which costs little phase accuracy), so the SNR floor only refuses a fringe no
/// stronger than what surrounds it. The phase limit keeps the coarse strips' position
/// error, 3 sigma, inside the ladder's tolerance of 0.3 fine periods (0.42 rad of coarse
/// phase with the 1.111 / 5 mm rulings).
impl Default for Quality {
    fn default() -> Quality {
        Quality {
            min_contrast: 0.08,
            min_snr: 1.0,
            max_phase_sigma: 0.14,
        }
    }
}

impl Quality {
    /// `Err(WeakFringes)` when the fit fails any threshold.
    pub fn check(&self, f: &PhaseFit) -> Result<(), Reason> {
        let ok = f.contrast() >= self.min_contrast
            && f.snr() >= self.min_snr
            && f.phase_sigma <= self.max_phase_sigma
            && f.phase.is_finite();
        if ok {
            Ok(())
        } else {
            Err(Reason::WeakFringes)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::RgbFrame;
    use crate::target::{Axis, Pitch, Target};
    use std::f64::consts::PI;

    /// Renders the moire brightness of one strip (cosine fringes, the exact phase model)
    /// into an otherwise flat frame, for a level camera.
    fn render(camera: &Camera, pose: &Pose, strip: &StripPhase) -> RgbFrame {
        let (w, h) = (camera.width() as usize, camera.height() as usize);
        let mut frame = RgbFrame::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let ray = camera.pixel_ray(Point2::new(x as f64, y as f64));
                let d = pose.camera_to_target_dir(&ray);
                let t = -pose.position.z / d.z;
                let p = pose.position + d * t;
                let (a, n) = strip.coords(p.xy());
                let inside =
                    a >= strip.start && a <= strip.end && n >= strip.band[0] && n <= strip.band[1];
                let v = if inside {
                    let phi = strip.phase(&pose.position, a, n);
                    60.0 + 40.0 * phi.cos()
                } else {
                    30.0
                };
                let i = 3 * (y * w + x);
                frame.data[i..i + 3].fill(v as u8);
            }
        }
        frame
    }

    #[test]
    fn phase_of_a_rendered_strip_matches_the_model() {
        let camera = Camera::default_eyecam();
        let target = Target::default_thesis();
        let g = target.grating(Axis::X, Pitch::Coarse).unwrap();
        let strip = StripPhase::new(g, &target.stack);
        let pose = Pose::from_rpy(Vector3::new(0.09, 0.17, 0.45), 0.05, -0.03, 0.2);
        let frame = render(&camera, &pose, &strip);
        let image = frame.view().unwrap();
        let map = PoseMap {
            camera: &camera,
            pose: &pose,
        };
        let mut profile = StripProfile::default();
        sample_strip(&image, &map, &strip, &Sampling::default(), &mut profile).unwrap();
        assert!(profile.visible_fraction() > 0.99);
        let mut theta = Vec::new();
        let f = measure(&profile, &strip, &pose.position, false, &mut theta).unwrap();
        let want = strip.start_phase(&pose.position);
        let err = (f.start_phase() - want + PI).rem_euclid(2.0 * PI) - PI;
        assert!(err.abs() < 0.03, "phase error {err}");
        assert!(f.fit.contrast() > 0.4);
        Quality::default().check(&f.fit).unwrap();
        // Phase elsewhere along the strip follows the model.
        let a = g.start + 0.05;
        let e2 = f.phase_at(&strip, a, g.band_centre())
            - strip.phase(&pose.position, a, g.band_centre());
        assert!(((e2 + PI).rem_euclid(2.0 * PI) - PI).abs() < 0.03);
    }

    #[test]
    fn strip_out_of_view_and_flat_strip_are_refused() {
        let camera = Camera::default_eyecam();
        let target = Target::default_thesis();
        let g = target.grating(Axis::Y, Pitch::Fine).unwrap();
        let strip = StripPhase::new(g, &target.stack);
        // Camera far to the side: the strip is outside the image.
        let pose = Pose::from_rpy(Vector3::new(1.5, 0.1, 0.4), 0.0, 0.0, 0.0);
        let frame = RgbFrame::new(640, 480);
        let image = frame.view().unwrap();
        let map = PoseMap {
            camera: &camera,
            pose: &pose,
        };
        let mut profile = StripProfile::default();
        let r = sample_strip(&image, &map, &strip, &Sampling::default(), &mut profile);
        assert_eq!(r, Err(Reason::OutOfView));
        // In view but a flat grey frame: the fit has no fringe and is refused as weak.
        let pose = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.0, 0.0, 0.0);
        let mut flat = RgbFrame::new(640, 480);
        flat.data.fill(90);
        let image = flat.view().unwrap();
        let map = PoseMap {
            camera: &camera,
            pose: &pose,
        };
        sample_strip(&image, &map, &strip, &Sampling::default(), &mut profile).unwrap();
        let mut theta = Vec::new();
        let f = measure(&profile, &strip, &pose.position, false, &mut theta).unwrap();
        assert_eq!(Quality::default().check(&f.fit), Err(Reason::WeakFringes));
    }
}
