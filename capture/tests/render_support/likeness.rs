//! How alike two renders of the same poses are, beyond geometry: the statistics of
//! [`super::fidelity`] gathered over a sample set, the reference frame against ours,
//! with the bars each must meet and why.
#![allow(dead_code)]

use super::fidelity::{
    fit_strip, flat_patch, floor_stats, light_profile, row_curvature, strip_pixels,
};
use estimator::{Camera, Pose, RgbImage, Target};
use nalgebra::Vector2;

/// The largest and the rms of a set of differences, with where the largest was.
#[derive(Debug, Clone, Default)]
pub struct Spread {
    pub max: f64,
    sum: f64,
    sum_sq: f64,
    n: usize,
    pub at: String,
}

impl Spread {
    fn add(&mut self, d: f64, at: impl FnOnce() -> String) {
        if !d.is_finite() {
            return;
        }
        if d.abs() > self.max {
            self.max = d.abs();
            self.at = at();
        }
        self.sum += d;
        self.sum_sq += d * d;
        self.n += 1;
    }
    /// The mean difference: a bias, where a single frame's estimate is too noisy.
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
    pub fn rms(&self) -> f64 {
        (self.sum_sq / self.n.max(1) as f64).sqrt()
    }
    pub fn count(&self) -> usize {
        self.n
    }
}

/// Bin width and reach of the lights' radial profile, in light radii.
const PROFILE_BIN: f64 = 0.1;
const PROFILE_REACH: f64 = 3.0;
/// Inner edge of the compared profile: closer in, few pixel centres fall in a bin.
const PROFILE_FROM: f64 = 0.5;

/// The statistics of one set. Ratios are compared as logarithms (a 5 % difference is
/// 0.049 either way), levels as 8-bit differences.
#[derive(Debug, Clone, Default)]
pub struct Likeness {
    /// Fringe depth (moire amplitude over mean, linear light) per strip.
    pub fringe_depth: Spread,
    /// The rulings' own fundamentals per strip: the sensor's MTF at 0.1 to 1.6
    /// cycles/px (blur width, pixel area, supersampling pattern).
    pub sharpness: Spread,
    /// Mean strip brightness (linear): the back-light's level.
    pub strip_level: Spread,
    /// Mean square second difference along rows in the strips: content near Nyquist.
    pub detail: Spread,
    /// Enclosure level per channel, levels.
    pub body_level: Spread,
    /// Noise spread on the enclosure per channel.
    pub noise: Spread,
    /// Correlation of the noise between channels.
    pub noise_correlation: Spread,
    floor: [[f64; 3]; 2],
    frames: usize,
    profile: Vec<([f64; 6], usize)>,
}

impl Likeness {
    /// Measures one pose's reference frame and our render of it.
    pub fn add(
        &mut self,
        reference: &RgbImage,
        ours: &RgbImage,
        cam: &Camera,
        target: &Target,
        pose: &Pose,
        label: &str,
    ) {
        let ln = |a: f64, b: f64| (b / a).ln();
        for g in &target.gratings {
            let at = || format!("{label} {}", g.name);
            let (Some(a), Some(b)) = (
                strip_pixels(reference, cam, target, g, pose, 0.0015),
                strip_pixels(ours, cam, target, g, pose, 0.0015),
            ) else {
                continue;
            };
            let (Some(fa), Some(fb)) = (fit_strip(&a, cam, pose, g), fit_strip(&b, cam, pose, g))
            else {
                continue;
            };
            self.fringe_depth.add(ln(fa.moire, fb.moire), at);
            self.strip_level.add(ln(fa.mean, fb.mean), at);
            // Only fundamentals measured to 10 % (near 1 cycle/px the pixel area all
            // but cancels them).
            if fa.top > 0.06 && fb.top > 0.06 && fa.top_sigma < 0.1 * fa.top {
                self.sharpness.add(ln(fa.top, fb.top), || {
                    format!("{} at {:.2} cycles/px", at(), fa.top_freq)
                });
            }
            self.detail.add(
                ln(row_curvature(&a, reference), row_curvature(&b, ours)),
                at,
            );
        }
        let (lo, hi) = (Vector2::new(0.07, 0.07), Vector2::new(0.14, 0.15));
        if let (Some(a), Some(b)) = (
            flat_patch(reference, cam, pose, lo, hi),
            flat_patch(ours, cam, pose, lo, hi),
        ) {
            for c in 0..3 {
                let at = || format!("{label} channel {c}");
                self.body_level.add(b.mean[c] - a.mean[c], at);
                self.noise.add(ln(a.spread[c], b.spread[c]), at);
            }
            self.noise_correlation
                .add(b.correlation - a.correlation, || label.to_string());
        }
        let (fa, fb) = (
            floor_stats(reference, cam, target, pose),
            floor_stats(ours, cam, target, pose),
        );
        for c in 0..3 {
            self.floor[0][c] += fa.0[c];
            self.floor[1][c] += fb.0[c];
        }
        self.frames += 1;
        let bins = (PROFILE_REACH / PROFILE_BIN).round() as usize;
        self.profile.resize(bins, ([0.0; 6], 0));
        for light in 0..5 {
            let (Some(a), Some(b)) = (
                light_profile(
                    reference,
                    cam,
                    target,
                    pose,
                    light,
                    PROFILE_BIN,
                    PROFILE_REACH,
                ),
                light_profile(ours, cam, target, pose, light, PROFILE_BIN, PROFILE_REACH),
            ) else {
                continue;
            };
            for (k, (x, y)) in a.iter().zip(&b).enumerate().take(bins) {
                if x.iter().chain(y).all(|v| v.is_finite()) {
                    let acc = &mut self.profile[k];
                    for c in 0..3 {
                        acc.0[c] += x[c];
                        acc.0[3 + c] += y[c];
                    }
                    acc.1 += 1;
                }
            }
        }
    }

    /// Mean floor level per channel, ours minus the reference's, over the set.
    pub fn floor_difference(&self) -> [f64; 3] {
        let n = self.frames.max(1) as f64;
        [0, 1, 2].map(|c| (self.floor[1][c] - self.floor[0][c]) / n)
    }

    /// The lights' mean radial profiles, (radius in radii, reference RGB, ours RGB),
    /// from `PROFILE_FROM` out.
    pub fn light_profile(&self) -> Vec<(f64, [f64; 3], [f64; 3])> {
        self.profile
            .iter()
            .enumerate()
            .filter(|(k, (_, n))| *n > 0 && (*k as f64 + 0.5) * PROFILE_BIN >= PROFILE_FROM)
            .map(|(k, (s, n))| {
                let m = s.map(|v| v / *n as f64);
                (
                    (k as f64 + 0.5) * PROFILE_BIN,
                    [m[0], m[1], m[2]],
                    [m[3], m[4], m[5]],
                )
            })
            .collect()
    }

    /// Largest difference of the mean light profiles over radii and channels, levels.
    pub fn light_profile_worst(&self) -> (f64, String) {
        let mut worst = (0.0, String::new());
        for (r, a, b) in self.light_profile() {
            for c in 0..3 {
                let d = (b[c] - a[c]).abs();
                if d > worst.0 {
                    worst = (
                        d,
                        format!(
                            "channel {c} at {r:.2} radii: ours {:.1}, reference {:.1}",
                            b[c], a[c]
                        ),
                    );
                }
            }
        }
        worst
    }

    pub fn print(&self, set: &str) {
        let row = |name: &str, s: &Spread, unit: &str| {
            println!(
                "{set} {name:19}: worst {:.4}{unit} (mean {:+.4}, rms {:.4}) over {} at {}",
                s.max,
                s.mean(),
                s.rms(),
                s.count(),
                s.at
            )
        };
        row("fringe depth", &self.fringe_depth, " ln");
        row("sharpness (MTF)", &self.sharpness, " ln");
        row("strip level", &self.strip_level, " ln");
        row("detail near Nyquist", &self.detail, " ln");
        row("enclosure level", &self.body_level, " levels");
        row("noise spread", &self.noise, " ln");
        row("noise correlation", &self.noise_correlation, "");
        let f = self.floor_difference();
        println!(
            "{set} floor level        : ours - reference {:+.2} {:+.2} {:+.2} levels",
            f[0], f[1], f[2]
        );
        let (w, at) = self.light_profile_worst();
        println!("{set} light profile      : worst {w:.2} levels, {at}");
    }
}
