//! Helpers shared by the moire and calibration tests: sample sets, truth, synthetic
//! light observations (the true light centres projected, with noise).
#![allow(dead_code)]

use estimator::{Camera, Pose, RgbFrame, Target};
use nalgebra::{Point2, Vector3};
use std::path::{Path, PathBuf};

/// `../shared/samples/<name>` beside the workspace, or `None` (the caller skips).
pub fn sample_dir(name: &str) -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/samples")
        .join(name);
    if dir.join("truth.csv").is_file() {
        Some(dir)
    } else {
        eprintln!("skipping: ../shared/samples not found");
        None
    }
}

pub struct TruthRow {
    pub frame: usize,
    pub t_ns: u64,
    pub kind: String,
    pub pose: Pose,
}

pub fn read_truth(dir: &Path) -> Vec<TruthRow> {
    let text = std::fs::read_to_string(dir.join("truth.csv")).expect("truth.csv");
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let v = |i: usize| f[i].parse::<f64>().expect("number");
            TruthRow {
                frame: f[0].parse().expect("frame"),
                t_ns: f[1].parse().expect("t_ns"),
                kind: f[2].to_string(),
                pose: Pose::from_wxyz(Vector3::new(v(3), v(4), v(5)), v(6), v(7), v(8), v(9)),
            }
        })
        .collect()
}

pub fn read_png(path: &Path) -> RgbFrame {
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("png file"));
    let mut decoder = png::Decoder::new(file);
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png data");
    assert_eq!(info.color_type, png::ColorType::Rgb, "RGB frames expected");
    buf.truncate(info.buffer_size());
    RgbFrame {
        width: info.width as usize,
        height: info.height as usize,
        data: buf,
    }
}

pub fn frame_path(dir: &Path, frame: usize) -> PathBuf {
    dir.join("frames").join(format!("{frame:06}.png"))
}

/// A small deterministic generator (tests must not depend on a random seed source).
pub struct Lcg(pub u64);
impl Lcg {
    pub fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
    }
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// The true light centres projected by `camera`, with `noise_px` Gaussian noise.
pub fn true_lights(
    camera: &Camera,
    target: &Target,
    pose: &Pose,
    noise_px: f64,
    rng: &mut Lcg,
) -> [Point2<f64>; 5] {
    target.light_positions().map(|p| {
        let c = pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0));
        let px = camera.project(&c).expect("light in front of the camera");
        Point2::new(
            px.x + noise_px * rng.normal(),
            px.y + noise_px * rng.normal(),
        )
    })
}

/// The truth perturbed the way a lights-only fit errs: up to ~5 mm and ~0.3 degrees,
/// position and attitude correlated the way perspective couples them (X with roll).
pub fn perturbed(pose: &Pose, rng: &mut Lcg) -> Pose {
    let (r, p, y) = pose.rpy();
    let d = 0.3f64.to_radians();
    let (dr, dp, dy) = (
        (rng.uniform() * 2.0 - 1.0) * d,
        (rng.uniform() * 2.0 - 1.0) * d,
        (rng.uniform() * 2.0 - 1.0) * d,
    );
    let h = pose.position.z;
    let dz = (rng.uniform() * 2.0 - 1.0) * 0.004;
    let pos = pose.position
        + Vector3::new(
            -h * dr * 0.8 + 0.001 * rng.normal(),
            -h * dp * 0.8 + 0.001 * rng.normal(),
            dz,
        );
    Pose::from_rpy(pos, r + dr, p + dp, y + dy)
}

/// Largest absolute errors over a set, and how many frames gave a fix.
#[derive(Debug, Default, Clone)]
pub struct Errors {
    pub max: [f64; 6],
    pub frames: usize,
    pub valid: usize,
    pub reasons: Vec<(usize, String)>,
    pub solve_ns: Vec<u128>,
    /// The moire solver's own share.
    pub moire_ns: Vec<u128>,
    /// Poses given on faulted frames that miss the bars.
    pub faulted_wrong: usize,
}

impl Errors {
    pub fn add(&mut self, est: &Pose, truth: &Pose) {
        let d = est.position - truth.position;
        let (r1, p1, y1) = est.rpy();
        let (r0, p0, y0) = truth.rpy();
        let wrap = |a: f64| {
            (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        };
        let e = [d.x, d.y, d.z, wrap(r1 - r0), wrap(p1 - p0), wrap(y1 - y0)];
        for (m, v) in self.max.iter_mut().zip(e) {
            *m = m.max(v.abs());
        }
    }
    /// A pose on a faulted frame: wrong when it misses the bars.
    pub fn add_faulted(&mut self, est: &Pose, truth: &Pose) {
        let mut e = Errors::default();
        e.add(est, truth);
        if e.max[..3].iter().any(|v| *v > 0.5e-3)
            || e.max[3..].iter().any(|v| v.to_degrees() > 0.05)
        {
            self.faulted_wrong += 1;
        }
    }
    pub fn print(&self, label: &str) {
        let mut t = self.solve_ns.clone();
        t.sort_unstable();
        let med = t.get(t.len() / 2).copied().unwrap_or(0) as f64 / 1e3;
        let p99 = t.get((t.len() * 99) / 100).copied().unwrap_or(0) as f64 / 1e3;
        println!(
            "{label}: valid {}/{} | max err x {:.3} y {:.3} z {:.3} mm | roll {:.4} pitch {:.4} yaw {:.4} deg | solve median {med:.0} us p99 {p99:.0} us",
            self.valid, self.frames,
            self.max[0] * 1e3, self.max[1] * 1e3, self.max[2] * 1e3,
            self.max[3].to_degrees(), self.max[4].to_degrees(), self.max[5].to_degrees()
        );
        if !self.moire_ns.is_empty() {
            let mut m = self.moire_ns.clone();
            m.sort_unstable();
            println!(
                "  moire solver alone: median {:.0} us, p99 {:.0} us",
                m[m.len() / 2] as f64 / 1e3,
                m[(m.len() * 99) / 100] as f64 / 1e3
            );
        }
        for (f, r) in &self.reasons {
            println!("  frame {f}: {r}");
        }
    }
}
