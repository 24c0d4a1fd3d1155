//! The synthetic camera: renders the RGB8 frame a calibrated camera sees of the
//! moire target from a given pose, the way the reference renders of
//! `shared/samples` are made (so the estimator can be tested on unlimited frames
//! with known truth).
//!
//! Per frame: every sub-pixel sample's ray (undistorted once per camera, [`rays`])
//! is cut with the target top; strips are traced through the stack with exact
//! refraction to the bottom ruling ([`optics`]); lights glow, the enclosure is flat
//! grey, the floor is tiled ([`scene`], [`floor`]). Then lens blur, gamma and sensor
//! noise ([`post`]) and, on demand, a fault ([`faults`]). Rows run in parallel
//! (rayon); the buffers live in the [`Renderer`], so a frame allocates nothing.
//!
//! A moving camera with a rolling shutter or a non-zero exposure
//! ([`Renderer::render_moving_into`], [`shutter`]) traces each row from the poses
//! of its own exposure window and averages them in linear light before the blur,
//! gamma and noise, as a sensor row integrates light before it is read (its
//! per-row corner buffer is sized once, on the first such frame).
//!
//! Modules:
//! - [`rays`]: the per-camera ray table.
//! - [`optics`]: refraction through the layer stack, Ronchi rulings.
//! - [`scene`]: what a ray sees, and the appearance constants.
//! - [`floor`]: the floor texture.
//! - [`trace`]: casting one row's samples, with per-pixel fast paths.
//! - [`post`]: blur, gamma, noise.
//! - [`shutter`]: row exposure times (rolling shutter) and motion-blur instants.
//! - [`faults`]: snow, tint, red blob, black.
//! - [`exposure`]: per-row gains on the ambient and the emitted light
//!   ([`Renderer::set_exposure`]: auto-exposure, flicker, dimming).

pub mod exposure;
pub mod faults;
pub mod floor;
pub mod optics;
pub mod post;
pub mod rays;
pub mod scene;
pub mod shutter;
pub mod trace;

pub use faults::{Fault, FrameKind};
pub use scene::{Appearance, RedBlob};
pub use shutter::Shutter;

use estimator::{Camera, Pose, RgbFrame, Target};
use post::{GammaLut, RowNoise};
use rayon::prelude::*;
use trace::{Extras, View};

/// How the sensor is simulated.
#[derive(Debug, Clone, Copy)]
pub struct RenderSettings {
    /// Samples per pixel side (1 ..= 8); 4 gives the 16 samples a pixel that make the
    /// fine rulings alias and average as on a real sensor.
    pub supersampling: usize,
    /// Lens blur, Gaussian standard deviation in pixels (0 ..= 5), applied to pixel
    /// values after the sample average (see [`post`] for why after).
    pub blur_sigma: f64,
    /// Sensor noise, standard deviation in 8-bit output levels (0 ..= 50), the same at
    /// every level.
    pub noise_sigma: f64,
    /// Correlation of the noise between the three channels of a pixel (0 ..= 1): a
    /// demosaicing sensor builds each pixel's colours from shared photosites, so their
    /// noise is partly common. It raises the noise of R + G + B (what the fringe stage
    /// reads) by sqrt(1 + 2 rho) over independent channels.
    pub noise_correlation: f64,
    /// Display gamma of the output (1 ..= 3).
    pub gamma: f64,
    pub look: Appearance,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            supersampling: 4,
            // Both measured on the reference renders by the fidelity checks of
            // tests/render_agreement.rs: 0.548 px from the rulings' fundamentals at
            // 0.15 to 1.6 cycles/px, 2.92 levels from flat enclosure and ink.
            blur_sigma: 0.55,
            noise_sigma: 2.92,
            // The references' channel noise correlates 0.26 (0.25 to 0.30 per frame).
            noise_correlation: 0.26,
            gamma: 2.2,
            look: Appearance::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("render settings: `{key}` {problem}")]
    Settings { key: &'static str, problem: String },
    #[error("shutter: `{key}` {problem}")]
    Shutter { key: &'static str, problem: String },
    #[error("pose: {0}")]
    Pose(String),
    #[error("output buffer holds {len} bytes, a {width}x{height} RGB8 frame needs {need}")]
    Buffer {
        len: usize,
        need: usize,
        width: usize,
        height: usize,
    },
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |key, problem: &str| {
            Err(RenderError::Settings {
                key,
                problem: problem.to_string(),
            })
        };
        if !(1..=8).contains(&self.supersampling) {
            return bad("supersampling", "must be 1 to 8 samples a pixel side");
        }
        if !(self.blur_sigma.is_finite() && (0.0..=5.0).contains(&self.blur_sigma)) {
            return bad("blur_sigma", "must be 0 to 5 px");
        }
        if !(self.noise_sigma.is_finite() && (0.0..=50.0).contains(&self.noise_sigma)) {
            return bad("noise_sigma", "must be 0 to 50 levels");
        }
        if !(self.noise_correlation.is_finite() && (0.0..=1.0).contains(&self.noise_correlation)) {
            return bad("noise_correlation", "must be 0 to 1");
        }
        if !(self.gamma.is_finite() && (1.0..=3.0).contains(&self.gamma)) {
            return bad("gamma", "must be 1 to 3");
        }
        Ok(())
    }
}

/// Renders frames of one target through one camera. Reuse it: building it
/// undistorts every sample ray (about 0.2 s at 640x480x16), a frame does not.
pub struct Renderer {
    camera: Camera,
    target: Target,
    settings: RenderSettings,
    rays: rays::RayTable,
    scene: scene::Scene,
    kernel: Vec<f32>,
    lut: GammaLut,
    corners: Vec<[f32; 2]>,
    /// A moving render's pixel corners, each row's own pair of corner rows (its
    /// upper and lower corners at the row's instant); sized on the first such frame.
    row_corners: Vec<[f32; 2]>,
    linear: Vec<f32>,
    blurred: Vec<f32>,
    /// The exposure gains of the frames being rendered (none by default).
    lighting: exposure::Lighting,
}

impl Renderer {
    pub fn new(
        camera: Camera,
        target: Target,
        settings: RenderSettings,
    ) -> Result<Renderer, RenderError> {
        settings.validate()?;
        let rays = rays::RayTable::new(&camera, settings.supersampling);
        let scene = scene::Scene::new(&target, settings.look);
        let (camera_w, camera_h) = (camera.width() as usize, camera.height() as usize);
        let n = camera_w * camera_h * 3;
        Ok(Renderer {
            kernel: post::gaussian_kernel(settings.blur_sigma),
            lut: GammaLut::new(settings.gamma),
            camera,
            target,
            settings,
            rays,
            scene,
            corners: vec![[0.0; 2]; (camera_w + 1) * (camera_h + 1)],
            row_corners: Vec::new(),
            linear: vec![0.0; n],
            blurred: vec![0.0; n],
            lighting: exposure::Lighting::default(),
        })
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }
    pub fn target(&self) -> &Target {
        &self.target
    }
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }
    /// Bytes of one packed RGB8 frame.
    pub fn frame_bytes(&self) -> usize {
        self.camera.width() as usize * self.camera.height() as usize * 3
    }

    /// Sets the exposure gains of the frames rendered from now on: `gains(row)` for
    /// each row (0 at the top), or `None` for none (the default). See [`exposure`].
    pub fn set_exposure(&mut self, gains: Option<&dyn Fn(usize) -> exposure::RowGain>) {
        let h = self.camera.height() as usize;
        self.lighting.set(&self.scene, h, gains);
    }

    /// The per-sample form of a pose; refuses poses the renderer cannot image.
    fn view(pose: &Pose) -> Result<View, RenderError> {
        if !pose.is_finite() {
            return Err(RenderError::Pose("not finite".into()));
        }
        let p = pose.position;
        if p.z < 1e-3 || p.z > 100.0 || p.x.abs() > 100.0 || p.y.abs() > 100.0 {
            return Err(RenderError::Pose(format!(
                "camera at ({:.3}, {:.3}, {:.3}) m: it must be above the target top (z > 1 mm) and within 100 m",
                p.x, p.y, p.z
            )));
        }
        let m = pose.rotation.to_rotation_matrix();
        let r = [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)] as f32));
        Ok(View {
            c: [p.x as f32, p.y as f32, p.z as f32],
            r,
        })
    }

    /// Draws random parameters for a fault of `kind` seen from `pose` (a red blob
    /// lands on visible floor).
    pub fn draw_fault<R: rand::Rng>(
        &self,
        kind: FrameKind,
        pose: &Pose,
        rng: &mut R,
    ) -> Result<Fault, RenderError> {
        let view = Self::view(pose)?;
        let (body, depth) = (self.scene.body, self.scene.floor_depth);
        let cam = &self.camera;
        Ok(Fault::draw(
            kind,
            rng,
            (cam.width(), cam.height()),
            |u, v| {
                let n = cam.pixel_to_normalized(nalgebra::Point2::new(u, v));
                faults::floor_point(&view, [n.x as f32, n.y as f32], &body, depth)
            },
        ))
    }

    /// Renders the frame seen from `pose` with `fault` into `out` (packed RGB8,
    /// `frame_bytes()` long, e.g. a loaned shared-memory slice). `seed` seeds the
    /// sensor noise: the same (pose, fault, seed) gives the same bytes.
    pub fn render_into(
        &mut self,
        pose: &Pose,
        fault: &Fault,
        seed: u64,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        self.check_buffer(out)?;
        let view = Self::view(pose)?;
        if let Fault::Black = fault {
            black_frame(out, self.camera.width() as usize, seed);
            return Ok(());
        }
        self.trace_still(&view, &extras_of(fault));
        self.finish(fault, seed, out);
        Ok(())
    }

    /// Renders the frame of a camera moving as `pose_at` says (the pose at an offset
    /// from the frame's time, s; 0 is the frame's time, that of the middle row) seen
    /// through `shutter`: each row from the poses of its own exposure window, the
    /// mean over [`Shutter::sub_exposures`] instants of it in linear light, then
    /// blur, gamma and noise as [`Renderer::render_into`]. With [`Shutter::GLOBAL`],
    /// or a shutter that reads all rows at once and a camera that does not move
    /// during the exposure, it gives `render_into`'s bytes at `pose_at(0)`. A fault
    /// is drawn for the frame's pose ([`Renderer::draw_fault`] at `pose_at(0)`).
    ///
    /// It costs about K still frames for K instants (1 without exposure, up to 16).
    pub fn render_moving_into(
        &mut self,
        pose_at: &(dyn Fn(f64) -> Pose + Sync),
        shutter: &Shutter,
        fault: &Fault,
        seed: u64,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        shutter.validate()?;
        self.check_buffer(out)?;
        let view = Self::view(&pose_at(0.0))?;
        if let Fault::Black = fault {
            black_frame(out, self.camera.width() as usize, seed);
            return Ok(());
        }
        let extras = extras_of(fault);
        let k = shutter.sub_exposures(&self.camera, pose_at);
        if shutter.readout_s == 0.0 && k == 1 {
            // One instant for every row: exactly the still frame at the frame's time.
            self.trace_still(&view, &extras);
        } else {
            self.trace_moving(pose_at, shutter, k, &extras)?;
        }
        self.finish(fault, seed, out);
        Ok(())
    }

    fn check_buffer(&self, out: &[u8]) -> Result<(), RenderError> {
        let (w, h) = (self.camera.width() as usize, self.camera.height() as usize);
        if out.len() != w * h * 3 {
            return Err(RenderError::Buffer {
                len: out.len(),
                need: w * h * 3,
                width: w,
                height: h,
            });
        }
        Ok(())
    }

    /// Linear pixel values of the frame seen from one view, into `linear`: corners
    /// once, shared by the rows above and below them.
    fn trace_still(&mut self, view: &View, extras: &Extras) {
        let w = self.camera.width() as usize;
        let n = self.rays.samples_per_side();
        let rays = &self.rays;
        self.corners
            .par_chunks_mut(w + 1)
            .zip(rays.corners().par_chunks(w + 1))
            .for_each(|(out, rays)| trace::corner_row(view, rays, out));
        let (base, lighting, corners) = (&self.scene, &self.lighting, &self.corners);
        self.linear
            .par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(v, row)| {
                let scene = lighting.scene(base, v);
                let upper = &corners[v * (w + 1)..(v + 1) * (w + 1)];
                let lower = &corners[(v + 1) * (w + 1)..(v + 2) * (w + 1)];
                trace::trace_row(scene, view, extras, rays.row(v), n * n, upper, lower, row)
            });
    }

    /// Linear pixel values of a moving camera's frame, into `linear`: row v is the
    /// mean of `k` traces, each from the view at one instant of its exposure window.
    ///
    /// A row casts its own upper and lower corners at each instant rather than
    /// sharing corner rows with its neighbours (which are exposed at other times):
    /// the footprint tests of [`trace`] then bound the very samples they classify,
    /// so the shortcuts stay exact however fast the camera moves. Corners cost a ray
    /// per pixel against `n * n` for the samples. `blurred` is free until the lens
    /// blur and holds each instant's row before it is added in.
    fn trace_moving(
        &mut self,
        pose_at: &(dyn Fn(f64) -> Pose + Sync),
        shutter: &Shutter,
        k: usize,
        extras: &Extras,
    ) -> Result<(), RenderError> {
        let (w, h) = (self.camera.width() as usize, self.camera.height() as usize);
        let n = self.rays.samples_per_side();
        if self.row_corners.len() != 2 * (w + 1) * h {
            self.row_corners = vec![[0.0; 2]; 2 * (w + 1) * h];
        }
        let (rays, base, lighting) = (&self.rays, &self.scene, &self.lighting);
        let corner_rays = rays.corners();
        let inv_k = 1.0 / k as f32;
        self.linear
            .par_chunks_mut(w * 3)
            .zip(self.blurred.par_chunks_mut(w * 3))
            .zip(self.row_corners.par_chunks_mut(2 * (w + 1)))
            .enumerate()
            .try_for_each(|(v, ((acc, scratch), corners))| {
                let (upper, lower) = corners.split_at_mut(w + 1);
                let scene = lighting.scene(base, v);
                let t_row = shutter.row_offset_s(v as f64, h);
                for i in 0..k {
                    let t = t_row + shutter.sub_exposure_offset_s(i, k);
                    let view = Self::view(&pose_at(t))?;
                    trace::corner_row(&view, &corner_rays[v * (w + 1)..(v + 1) * (w + 1)], upper);
                    let below = &corner_rays[(v + 1) * (w + 1)..(v + 2) * (w + 1)];
                    trace::corner_row(&view, below, lower);
                    let px = rays.row(v);
                    if i == 0 {
                        trace::trace_row(scene, &view, extras, px, n * n, upper, lower, acc);
                    } else {
                        trace::trace_row(scene, &view, extras, px, n * n, upper, lower, scratch);
                        acc.iter_mut()
                            .zip(scratch.iter())
                            .for_each(|(a, s)| *a += s);
                    }
                }
                if k > 1 {
                    acc.iter_mut().for_each(|a| *a *= inv_k);
                }
                Ok(())
            })
    }

    /// Lens blur, gains, gamma, noise and snow: `linear` to the output bytes.
    fn finish(&mut self, fault: &Fault, seed: u64, out: &mut [u8]) {
        let (w, h) = (self.camera.width() as usize, self.camera.height() as usize);
        let gain = match fault {
            Fault::Tint { gain } => *gain,
            _ => [1.0; 3],
        };
        // Lens blur: rows into `blurred`, then columns back into `linear`.
        let kernel = &self.kernel;
        self.blurred
            .par_chunks_mut(w * 3)
            .zip(self.linear.par_chunks(w * 3))
            .for_each(|(dst, src)| post::blur_row(src, dst, kernel));
        let blurred = &self.blurred;
        self.linear
            .par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(v, dst)| post::blur_column_row(blurred, w * 3, h, v, kernel, dst));
        let (linear, lut) = (&self.linear, &self.lut);
        let noise = post::PixelNoise::new(
            self.settings.noise_sigma as f32,
            self.settings.noise_correlation as f32,
        );
        out.par_chunks_mut(w * 3).enumerate().for_each(|(v, row)| {
            let mut draws = RowNoise::new(seed, v, 1.0);
            post::finish_row(
                &linear[v * w * 3..(v + 1) * w * 3],
                gain,
                lut,
                noise,
                &mut draws,
                row,
            );
            if let Fault::Snow { density, sigma } = fault {
                let mut snow = RowNoise::new(seed ^ 0x5a0e_5a0e, v, *sigma);
                faults::snow_row(row, &mut snow, *density);
            }
        });
    }

    /// Renders into a new frame.
    pub fn render(
        &mut self,
        pose: &Pose,
        fault: &Fault,
        seed: u64,
    ) -> Result<RgbFrame, RenderError> {
        let (w, h) = (self.camera.width() as usize, self.camera.height() as usize);
        let mut frame = RgbFrame::new(w, h);
        self.render_into(pose, fault, seed, &mut frame.data)?;
        Ok(frame)
    }
}

/// What a fault adds to the scene itself.
fn extras_of(fault: &Fault) -> Extras {
    Extras {
        blob: match fault {
            Fault::RedBlob(b) => Some(*b),
            _ => None,
        },
    }
}

/// No picture: the receiver's black, a level or two of noise.
fn black_frame(out: &mut [u8], width: usize, seed: u64) {
    out.par_chunks_mut(width * 3)
        .enumerate()
        .for_each(|(v, row)| {
            let mut noise = RowNoise::new(seed, v, 1.5);
            for o in row.iter_mut() {
                *o = noise.gaussian().abs().round().min(255.0) as u8;
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// K instants of a still camera average to the one instant: the sum over the
    /// exposure adds no bias (the public path takes one instant for a still camera,
    /// so only here are several of them compared).
    #[test]
    fn averaging_still_instants_keeps_the_still_frame() {
        let settings = RenderSettings {
            supersampling: 1,
            ..RenderSettings::default()
        };
        let (camera, target) = (Camera::default_eyecam(), Target::default_thesis());
        let mut r = Renderer::new(camera, target, settings).unwrap();
        let pose = Pose::from_rpy(Vector3::new(0.1075, 0.1397, 0.6), 0.02, 0.0, 0.1);
        r.trace_still(&Renderer::view(&pose).unwrap(), &Extras::default());
        let want = r.linear.clone();
        let shutter = Shutter::new(0.03, 0.01).unwrap();
        r.trace_moving(&|_| pose, &shutter, 5, &Extras::default())
            .unwrap();
        let worst = want
            .iter()
            .zip(&r.linear)
            .map(|(a, b)| (a - b).abs() / a.abs().max(1e-3))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{worst}");
    }
}
