//! The estimator is as accurate on our frames as on the independent renderer's: a
//! renderer that is easier (or harder) than reality would make every accuracy figure
//! measured on it meaningless.
//!
//! Every good frame of `../shared/samples/static` and `flight` is rendered from its
//! true pose; the default estimator (method moire, no reference) runs over the sample
//! frames and, separately, over ours, each set as one stream in its own order. Per
//! altitude band (0.30-0.45-0.60-0.75-0.90 m, those of the grid scenarios), the rms
//! and the largest errors against truth.csv, position (worst axis) and attitude
//! (worst angle), must agree within a factor of two either way, and ours must give
//! as many poses. Skips when `../shared/samples` is absent.

mod render_support;

use capture::render::{Fault, RenderSettings, Renderer};
use estimator::{Camera, Estimator, EstimatorOptions, Method, Pose, RgbImage, Target};
use render_support::{load_png, samples_dir, truth, wrap};

const BANDS: [[f64; 2]; 4] = [[0.30, 0.45], [0.45, 0.60], [0.60, 0.75], [0.75, 0.90]];

/// Errors of one source (the samples or ours) in one band.
#[derive(Debug, Clone, Copy, Default)]
struct Errors {
    frames: usize,
    valid: usize,
    /// Largest and sum of squares of the worst-axis position error (m) and the
    /// worst-angle attitude error (rad) of each valid frame.
    max: [f64; 2],
    sum_sq: [f64; 2],
}

impl Errors {
    fn add(&mut self, est: Option<&Pose>, truth: &Pose) {
        self.frames += 1;
        let Some(est) = est else { return };
        self.valid += 1;
        let d = est.position - truth.position;
        let (r1, p1, y1) = est.rpy();
        let (r0, p0, y0) = truth.rpy();
        let e = [
            d.amax(),
            [r1 - r0, p1 - p0, y1 - y0]
                .iter()
                .fold(0.0f64, |a, v| a.max(wrap(*v).abs())),
        ];
        for ((max, sum_sq), e) in self.max.iter_mut().zip(&mut self.sum_sq).zip(e) {
            *max = max.max(e);
            *sum_sq += e * e;
        }
    }
    fn rms(&self, k: usize) -> f64 {
        (self.sum_sq[k] / self.valid.max(1) as f64).sqrt()
    }
}

/// Per band, [samples, ours].
type Table = [[Errors; 2]; 4];

fn band(z: f64) -> Option<usize> {
    BANDS.iter().position(|b| z >= b[0] && z < b[1])
}

/// Runs both streams of every set; None when the samples are absent.
fn measure(settings: RenderSettings) -> Option<Table> {
    let dir = samples_dir()?;
    let (cam, target) = (Camera::default_eyecam(), Target::default_thesis());
    let mut renderer = Renderer::new(cam.clone(), target.clone(), settings).unwrap();
    let mut table = Table::default();
    for (set_index, set) in ["static", "flight"].iter().enumerate() {
        let dir = dir.join(set);
        let new_estimator = || {
            Estimator::new(
                cam.clone(),
                target.clone(),
                Method::Moire,
                EstimatorOptions::default(),
            )
        };
        let mut streams = [new_estimator(), new_estimator()];
        for (frame, kind, pose) in truth(&dir.join("truth.csv")) {
            if kind != "good" {
                continue;
            }
            let t_ns = frame as u64 * 50_000_000;
            let (w, h, data) = load_png(&dir.join(format!("frames/{frame:06}.png")));
            let reference = RgbImage::new(w, h, 3 * w, &data).unwrap();
            let seed = (set_index * 1000 + frame) as u64;
            let ours = renderer.render(&pose, &Fault::None, seed).unwrap();
            let images = [reference, ours.view().unwrap()];
            let Some(b) = band(pose.position.z) else {
                continue;
            };
            for (k, image) in images.iter().enumerate() {
                let fix = streams[k].estimate(image, t_ns, None);
                table[b][k].add(fix.as_ref().ok().map(|f| &f.pose), &pose);
            }
        }
    }
    Some(table)
}

/// Prints the table; returns the bars missed.
fn judge(table: &Table) -> Vec<String> {
    let mut missed = Vec::new();
    println!("band m     | frames | valid samples/ours | position mm: max samples ours, rms samples ours | attitude deg: max samples ours, rms samples ours");
    for (b, [s, o]) in BANDS.iter().zip(table) {
        let name = format!("{:.2}-{:.2}", b[0], b[1]);
        println!(
            "{name} | {:6} | {:3}/{:<3} | {:.3} {:.3}  {:.3} {:.3} | {:.4} {:.4}  {:.4} {:.4}",
            s.frames,
            s.valid,
            o.valid,
            s.max[0] * 1e3,
            o.max[0] * 1e3,
            s.rms(0) * 1e3,
            o.rms(0) * 1e3,
            s.max[1].to_degrees(),
            o.max[1].to_degrees(),
            s.rms(1).to_degrees(),
            o.rms(1).to_degrees(),
        );
        if s.frames < 5 {
            missed.push(format!("{name} m: only {} frames", s.frames));
            continue;
        }
        if o.valid < s.valid.min(o.frames) {
            missed.push(format!(
                "{name} m: {} poses from ours, {} from the samples",
                o.valid, s.valid
            ));
        }
        for (what, k) in [("position", 0), ("attitude", 1)] {
            for (stat, a, b) in [("largest", s.max[k], o.max[k]), ("rms", s.rms(k), o.rms(k))] {
                let ratio = b / a;
                if !(0.5..=2.0).contains(&ratio) {
                    missed.push(format!(
                        "{name} m: {stat} {what} error on ours is {ratio:.2} times the samples'"
                    ));
                }
            }
        }
    }
    missed
}

#[test]
fn the_estimator_is_as_accurate_on_our_frames_as_on_the_samples() {
    let Some(table) = measure(RenderSettings::default()) else {
        return;
    };
    let missed = judge(&table);
    assert!(missed.is_empty(), "{missed:#?}");
}

/// The bar can fail: frames with four times the sensor noise make the estimator
/// measurably worse than on the samples.
#[test]
fn a_noisier_renderer_misses_the_bar() {
    let noisy = RenderSettings {
        noise_sigma: 4.0 * RenderSettings::default().noise_sigma,
        ..RenderSettings::default()
    };
    let Some(table) = measure(noisy) else {
        return;
    };
    let missed = judge(&table);
    println!("{missed:#?}");
    assert!(
        missed.iter().any(|m| m.contains("times the samples'")),
        "four times the noise went unseen"
    );
}
