//! The red-light stage: find the target's five lights in a frame, label them A..E and
//! measure their centres to a fraction of a pixel.
//!
//! It is the gate of every method: a frame goes on to a pose only when exactly one set
//! of red blobs is a plausible view of the known light layout. Everything else is a
//! [`Reason`]: no picture, too few lights, more than one light cut by the image border
//! (one cut light is labelled and flagged, its centroid left out), no set that fits,
//! or two sets that fit (a red object on the floor can mimic a light; the stage refuses
//! to guess rather than risk a wrong pose).

pub mod balance;
pub mod blob;
pub mod chroma;
pub mod layout;
pub mod luma;
pub mod siting;

use crate::camera::Camera;
use crate::estimate::Reason;
use crate::image::RgbImage;
use crate::motion::FrameMotion;
use crate::pnp::PnpFit;
use crate::target::Target;
use blob::{Balance, Blob, BlobOptions, BlobScanner};
use chroma::ChromaResolution;
use layout::{LayoutOptions, Search};
use nalgebra::Point2;
use siting::ChromaSiting;

/// The five lights of one frame, A..E.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightSet {
    /// Centroids in distorted pixel coordinates (pixel centres at integers), A..E.
    pub pixels: [Point2<f64>; 5],
    /// Blob areas, pixels, A..E.
    pub areas: [usize; 5],
    /// Peak balanced redness above the local background, A..E.
    pub contrast: [f64; 5],
    /// How far A lies from where the other four put it, pixels.
    pub a_residual_px: f64,
    /// Red blobs that passed the size and shape checks (5 without distractors).
    pub candidates: usize,
    /// The rigid pose fit of the lights (perspective-n-point), which the layout check
    /// already ran: of the four whole ones when one is cut.
    pub fit: PnpFit,
    /// The light (0..5 = A..E) the image border cuts, if one does: it was labelled
    /// from where the other four put it, but its centroid is not a measurement.
    pub cut: Option<usize>,
    /// Whether the frame's chroma was full or reduced ([`chroma`]): reduced, the
    /// centroids are the lights' luma centroids.
    pub chroma: ChromaResolution,
}

/// All thresholds of the light stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightOptions {
    pub blob: BlobOptions,
    pub layout: LayoutOptions,
    /// A frame without red blobs has no picture when its mean channel level (0..=255)
    /// is below `dark_level` (black, a blackout) or its grid pixels span less than
    /// `flat_spread` (a uniform frame: lens cap, saturated, a stuck sensor).
    pub dark_level: f64,
    pub flat_spread: f64,
}

impl Default for LightOptions {
    fn default() -> Self {
        LightOptions {
            blob: BlobOptions::default(),
            layout: LayoutOptions::default(),
            dark_level: 6.0,
            flat_spread: 8.0,
        }
    }
}

/// The light stage with its buffers kept between frames.
#[derive(Debug, Clone, Default)]
pub struct LightFinder {
    pub options: LightOptions,
    scanner: BlobScanner,
    /// The blobs of the last frame (for diagnostics and tests), chroma siting taken off.
    blobs: Vec<Blob>,
    /// Where this camera's chroma sits, learnt from the lights of earlier frames.
    siting: ChromaSiting,
    /// The blobs' redness centroids, as measured (before luma or siting).
    redness: Vec<Point2<f64>>,
}

impl LightFinder {
    pub fn new(options: LightOptions) -> LightFinder {
        LightFinder {
            options,
            ..LightFinder::default()
        }
    }

    /// The red blobs of the last frame, strongest first.
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs
    }

    /// The chroma siting learnt so far (see [`siting`]).
    pub fn siting(&self) -> &ChromaSiting {
        &self.siting
    }

    /// On a reduced-chroma frame, every blob is placed by its luma centroid, started
    /// from its redness centroid with the learnt siting taken off; where the luma disc
    /// does not fit (a light at the image border), the corrected redness centroid stays.
    fn place_by_luma(&mut self, image: &RgbImage, balance: &Balance) {
        let offset = self.siting.offset();
        self.redness.clear();
        for b in &mut self.blobs {
            self.redness.push(b.centre);
            b.centre -= offset;
            if !b.at_border {
                if let Some(c) = luma::centroid(image, b.centre, b.area, red_gate(balance, b)) {
                    b.centre = c;
                }
            }
        }
    }

    /// The matched lights' redness-minus-luma differences teach the siting (not the
    /// other blobs: a red object on the floor is no light).
    fn learn_siting(
        &mut self,
        image: &RgbImage,
        balance: &Balance,
        index: &[usize; 5],
        cut: Option<usize>,
    ) {
        for (k, &i) in index.iter().enumerate() {
            let b = &self.blobs[i];
            if cut == Some(k) || b.at_border {
                continue;
            }
            if let Some(l) = luma::centroid(image, b.centre, b.area, red_gate(balance, b)) {
                self.siting.add(self.redness[i] - l);
            }
        }
    }

    /// Finds, labels and measures the five lights of a global-shutter frame.
    pub fn find(
        &mut self,
        image: &RgbImage,
        camera: &Camera,
        target: &Target,
    ) -> Result<LightSet, Reason> {
        self.find_moving(image, camera, target, &FrameMotion::Global)
    }

    /// Finds, labels and measures the five lights of a frame taken with `motion`: with
    /// a known rolling-shutter motion every blob is moved to the middle row's time
    /// before the layout search; with a rolling shutter whose motion is not known yet
    /// the layout's rigid-fit limits are widened by the skew the readout can cause
    /// ([`FrameMotion::skew_allowance_px`]), so that the track can start.
    pub fn find_moving(
        &mut self,
        image: &RgbImage,
        camera: &Camera,
        target: &Target,
        motion: &FrameMotion,
    ) -> Result<LightSet, Reason> {
        let mut opt = self.options;
        let allow = motion.skew_allowance_px();
        opt.layout.max_rms_px += 0.5 * allow;
        opt.layout.max_residual_px += allow;
        opt.layout.a_residual_px += allow;
        let balance = Balance::of_frame(image);
        self.blobs = self.scanner.scan(image, &balance, &opt.blob);
        let chroma = ChromaResolution::of_frame(image);
        if chroma == ChromaResolution::Reduced {
            self.place_by_luma(image, &balance);
        }
        if let Some(m) = motion.known() {
            for b in &mut self.blobs {
                b.centre = m.unroll_pixel(camera, b.centre);
            }
        }
        let any_cut = self.blobs.iter().any(|b| b.at_border);
        if self.blobs.len() < 5 {
            let no_picture =
                balance.mean_level < opt.dark_level || balance.spread < opt.flat_spread;
            return Err(if no_picture && self.blobs.is_empty() {
                Reason::NoPicture
            } else if any_cut {
                Reason::OutOfView
            } else {
                Reason::TooFewLights
            });
        }
        let found = layout::search(&self.blobs, camera, target, &opt.layout);
        match found {
            Search::Found(m) => {
                if chroma == ChromaResolution::Reduced {
                    self.learn_siting(image, &balance, &m.index, m.cut);
                }
                let set = m.index.map(|i| &self.blobs[i]);
                Ok(LightSet {
                    pixels: set.map(|b| b.centre),
                    areas: set.map(|b| b.area),
                    contrast: set.map(|b| b.contrast),
                    a_residual_px: m.a_residual_px,
                    candidates: self.blobs.len(),
                    fit: m.fit,
                    cut: m.cut,
                    chroma,
                })
            }
            Search::Ambiguous => Err(Reason::AmbiguousLights),
            Search::None if any_cut => Err(Reason::OutOfView),
            Search::None => Err(Reason::NoLayoutMatch),
        }
    }
}

/// The pixels that may weigh in a light's luma centroid: red at 3 % of the
/// light's own contrast.
fn red_gate<'a>(balance: &'a Balance, blob: &Blob) -> luma::RedGate<'a> {
    luma::RedGate {
        balance,
        min_redness: (0.03 * blob.contrast) as i32,
    }
}

/// Finds the five lights of a frame with the default options (allocates its buffers;
/// keep a [`LightFinder`] to reuse them frame after frame).
pub fn find_lights(image: &RgbImage, camera: &Camera, target: &Target) -> Result<LightSet, Reason> {
    LightFinder::default().find(image, camera, target)
}
