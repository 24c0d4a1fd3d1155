//! Agreement with the independent renderer of `shared/samples`: render the true
//! pose of every sample frame and measure both images the same way.
//!
//! Geometry:
//! - Red-light centroids: red-weighted centroid in a window around the projected
//!   centre; the two must agree within 0.3 px.
//! - Moire phase of each strip: least-squares fit of a + b cos(Phi) + c sin(Phi)
//!   along the strip's centre line, Phi(s) = 2 pi delta(s) / L the exact moire phase
//!   of the true pose (it carries the apparent frequency and its chirp); the two
//!   fitted phases must agree within 0.1 rad.
//!
//! Likeness (how the frames were made, see `render_support/likeness.rs`), with bars
//! set where a difference would change what the estimator sees:
//! - fringe depth and strip level within 3 %: the phase noise of a strip scales
//!   with 1 / depth, so the estimator's precision follows within 3 %;
//! - sharpness (the rulings' fundamentals, i.e. the MTF at 0.1 to 1.6 cycles/px)
//!   within 3 % rms and 8 % at worst: the aliased fine ruling is what biases the
//!   fringe phase near 0.55 m, and a 0.05 px change of blur moves it by 10 to 25 %;
//! - content near Nyquist within 5 % rms and 15 % at worst;
//! - enclosure level within 1 level; noise spread within 2 % and the noise's channel
//!   correlation within 0.03 on average over the set (a patch's spread is known to
//!   2 or 3 % per frame; R + G + B noise follows sqrt(1 + 2 rho));
//! - mean floor level within 2 levels; the lights' mean radial profile within 2.5
//!   levels at every radius from half a radius out (the light stage thresholds on
//!   it; the glow model before it was measured missed by 20 levels at the rim).
//!
//! Prints every per-frame difference and the likeness summary. Skips when
//! `../shared/samples` is absent.

mod render_support;

use capture::render::{Fault, RenderSettings, Renderer};
use estimator::{Camera, Pose, RgbImage, Target};
use render_support::likeness::Likeness;
use render_support::{light_window, load_png, red_centroid, samples_dir, strip_phase, truth, wrap};

#[derive(Default)]
struct Agreement {
    worst_centroid: f64,
    worst_phase: f64,
    phases: usize,
    centroids: usize,
    look: Likeness,
}

/// Measures our render of `pose` against the reference frame.
fn compare_frame(
    renderer: &mut Renderer,
    reference: &RgbImage,
    pose: &Pose,
    seed: u64,
    line: &mut String,
    acc: &mut Agreement,
) {
    let cam: Camera = renderer.camera().clone();
    // Measure with the nominal target: the reference was rendered from it.
    let target = Target::default_thesis();
    let frame = renderer.render(pose, &Fault::None, seed).unwrap();
    let ours = frame.view().unwrap();
    *line += " centroid diff px";
    for light in 0..5 {
        let Some((c, r)) = light_window(&cam, &target, pose, light) else {
            continue;
        };
        let (Some(a), Some(b)) = (red_centroid(reference, c, r), red_centroid(&ours, c, r)) else {
            continue;
        };
        acc.worst_centroid = acc.worst_centroid.max((a - b).norm());
        acc.centroids += 1;
        *line += &format!(" {:+.3},{:+.3}", b.x - a.x, b.y - a.y);
    }
    *line += " | phase diff rad";
    for g in &target.gratings {
        match (
            strip_phase(reference, &cam, &target, g, pose, 0.0),
            strip_phase(&ours, &cam, &target, g, pose, 0.0),
        ) {
            (Some(a), Some(b)) => {
                let d = wrap(b - a);
                acc.worst_phase = acc.worst_phase.max(d.abs());
                acc.phases += 1;
                *line += &format!(" {}:{:+.3}", g.name, d);
            }
            _ => *line += &format!(" {}:--", g.name),
        }
    }
    acc.look.add(
        reference,
        &ours,
        &cam,
        &target,
        pose,
        &format!("frame {seed}"),
    );
}

/// Every `step`-th good frame of a sample set against our render with `settings`.
fn compare_set(set: &str, step: usize, settings: RenderSettings) -> Option<Agreement> {
    let dir = samples_dir()?.join(set);
    let mut renderer =
        Renderer::new(Camera::default_eyecam(), Target::default_thesis(), settings).unwrap();
    let mut acc = Agreement::default();
    for (frame, kind, pose) in truth(&dir.join("truth.csv")).into_iter().step_by(step) {
        if kind != "good" {
            continue;
        }
        let (w, h, data) = load_png(&dir.join(format!("frames/{frame:06}.png")));
        let reference = RgbImage::new(w, h, 3 * w, &data).unwrap();
        let mut line = format!("{set} {frame:3}:");
        compare_frame(
            &mut renderer,
            &reference,
            &pose,
            frame as u64,
            &mut line,
            &mut acc,
        );
        println!("{line}");
    }
    println!(
        "{set}: worst centroid difference {:.3} px over {} lights, worst phase difference {:.3} rad over {} strips",
        acc.worst_centroid, acc.centroids, acc.worst_phase, acc.phases
    );
    acc.look.print(set);
    Some(acc)
}

/// The likeness bars a set misses, one line each (empty when it meets them all).
fn likeness_failures(l: &Likeness) -> Vec<String> {
    let floor = l.floor_difference().map(f64::abs);
    let (light, light_at) = l.light_profile_worst();
    let set = "over the set";
    // (what, measured, bar, where). Single fits of a weak fundamental carry up to 10 %
    // of noise, hence a loose bar on the worst sharpness and a tight one on its rms; a
    // patch's noise spread is known to 2 or 3 % per frame, hence bars on the means.
    let (noise, rho) = (l.noise.mean().abs(), l.noise_correlation.mean().abs());
    #[rustfmt::skip]
    let rows = [
        ("fringe depth (ln ratio)", l.fringe_depth.max, 0.03, l.fringe_depth.at.as_str()),
        ("strip level (ln ratio)", l.strip_level.max, 0.03, &l.strip_level.at),
        ("sharpness (ln ratio)", l.sharpness.max, 0.08, &l.sharpness.at),
        ("sharpness (rms ln ratio)", l.sharpness.rms(), 0.03, set),
        ("detail near Nyquist (ln ratio)", l.detail.max, 0.15, &l.detail.at),
        ("detail near Nyquist (rms ln ratio)", l.detail.rms(), 0.05, set),
        ("enclosure level (levels)", l.body_level.max, 1.0, &l.body_level.at),
        ("noise spread (mean ln ratio)", noise, 0.02, set),
        ("noise correlation (mean difference)", rho, 0.03, set),
        ("floor level (levels)", floor[0].max(floor[1]).max(floor[2]), 2.0, set),
        ("light profile (levels)", light, 2.5, &light_at),
    ];
    let mut out: Vec<String> = rows
        .iter()
        .filter(|(_, got, bar, _)| got.is_nan() || got > bar)
        .map(|(name, got, bar, at)| format!("{name}: {got:.4} over the bar {bar} ({at})"))
        .collect();
    for (name, s, least) in [("sharpness", &l.sharpness, 10), ("noise", &l.noise, 10)] {
        if s.count() < least {
            out.push(format!("{name}: only {} measurements", s.count()));
        }
    }
    out
}

/// Renders every `step`-th frame of `set` and checks every bar; `frames` is how many
/// good frames that must give.
fn check_set(set: &str, step: usize, frames: usize) {
    let Some(a) = compare_set(set, step, RenderSettings::default()) else {
        return;
    };
    assert!(
        a.centroids >= frames * 3 && a.phases >= frames * 3,
        "too few measurements"
    );
    assert!(
        a.worst_centroid < 0.3,
        "centroids differ by {:.3} px",
        a.worst_centroid
    );
    assert!(
        a.worst_phase < 0.1,
        "moire phases differ by {:.3} rad",
        a.worst_phase
    );
    let failures = likeness_failures(&a.look);
    assert!(failures.is_empty(), "{set}: {failures:#?}");
}

#[test]
fn static_samples_agree_with_the_independent_renderer() {
    check_set("static", 1, 24);
}

#[test]
fn flight_samples_agree_with_the_independent_renderer() {
    check_set("flight", 4, 20);
}

/// The comparison can fail: a renderer whose strips are misaligned by 0.3 rad, or
/// whose camera is shifted by half a pixel, is caught on the same frames.
#[test]
fn the_comparison_detects_a_wrong_renderer() {
    let Some(dir) = samples_dir() else { return };
    let dir = dir.join("static");
    let (frame, _, pose) = truth(&dir.join("truth.csv")).swap_remove(5);
    let (w, h, data) = load_png(&dir.join(format!("frames/{frame:06}.png")));
    let reference = RgbImage::new(w, h, 3 * w, &data).unwrap();
    let check = |camera: Camera, target: Target| {
        let mut r = Renderer::new(camera, target, RenderSettings::default()).unwrap();
        let mut acc = Agreement::default();
        let mut line = String::new();
        compare_frame(&mut r, &reference, &pose, 1, &mut line, &mut acc);
        (acc, line)
    };

    let mut shifted_target = Target::default_thesis();
    for g in &mut shifted_target.gratings {
        g.phase_offset += 0.3;
    }
    let (acc, line) = check(Camera::default_eyecam(), shifted_target);
    println!("misaligned strips:{line}");
    assert!(
        acc.worst_phase > 0.2,
        "a 0.3 rad misalignment went unseen: {line}"
    );

    let cam = Camera::default_eyecam();
    let (f, (cx, cy)) = (cam.focal(), cam.principal_point());
    let shifted = cam
        .with_intrinsics(f, (cx + 0.5, cy), cam.distortion())
        .unwrap();
    let (acc, line) = check(shifted, Target::default_thesis());
    println!("camera shifted 0.5 px:{line}");
    assert!(
        acc.worst_centroid > 0.3,
        "a 0.5 px camera shift went unseen: {line}"
    );
}

/// The likeness bars can fail: a sensor 0.05 px sharper with independent channel
/// noise (this renderer before it was measured against the references) misses them.
#[test]
fn the_likeness_bars_detect_a_different_sensor() {
    let sharper = RenderSettings {
        blur_sigma: 0.5,
        noise_correlation: 0.0,
        ..RenderSettings::default()
    };
    let Some(a) = compare_set("static", 3, sharper) else {
        return;
    };
    let failures = likeness_failures(&a.look);
    println!("{failures:#?}");
    for what in ["sharpness", "noise correlation"] {
        assert!(
            failures.iter().any(|f| f.starts_with(what)),
            "{what} went unseen: {failures:#?}"
        );
    }
}
