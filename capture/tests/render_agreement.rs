//! Agreement with the independent renderer of `shared/samples`: render the true
//! pose of every sample frame and measure both images the same way.
//!
//! - Red-light centroids: red-weighted centroid in a window around the projected
//!   centre; the two must agree within 0.3 px.
//! - Moire phase of each strip: least-squares fit of a + b cos(Phi) + c sin(Phi)
//!   along the strip's centre line, Phi(s) = 2 pi delta(s) / L the exact moire phase
//!   of the true pose (it carries the apparent frequency and its chirp); the two
//!   fitted phases must agree within 0.1 rad.
//!
//! Prints every per-frame difference. Skips when `../shared/samples` is absent.

mod render_support;

use capture::render::{Fault, RenderSettings, Renderer};
use estimator::{Camera, Pose, RgbImage, Target};
use render_support::{light_window, load_png, red_centroid, samples_dir, strip_phase, truth, wrap};

struct Agreement {
    worst_centroid: f64,
    worst_phase: f64,
    phases: usize,
    centroids: usize,
}

/// Measures our render of `pose` (with `ours_target`) against the reference frame.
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
}

fn compare_set(set: &str, step: usize) -> Option<Agreement> {
    let dir = samples_dir()?.join(set);
    let mut renderer = Renderer::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        RenderSettings::default(),
    )
    .unwrap();
    let mut acc = Agreement {
        worst_centroid: 0.0,
        worst_phase: 0.0,
        phases: 0,
        centroids: 0,
    };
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
    Some(acc)
}

#[test]
fn static_samples_agree_with_the_independent_renderer() {
    let Some(a) = compare_set("static", 1) else {
        return;
    };
    assert!(
        a.centroids >= 24 * 3 && a.phases >= 24 * 3,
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
}

#[test]
fn flight_samples_agree_with_the_independent_renderer() {
    let Some(a) = compare_set("flight", 4) else {
        return;
    };
    assert!(
        a.centroids >= 20 * 3 && a.phases >= 20 * 3,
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

    let mut shifted_target = Target::default_thesis();
    for g in &mut shifted_target.gratings {
        g.phase_offset += 0.3;
    }
    let mut r = Renderer::new(
        Camera::default_eyecam(),
        shifted_target,
        RenderSettings::default(),
    )
    .unwrap();
    let mut acc = Agreement {
        worst_centroid: 0.0,
        worst_phase: 0.0,
        phases: 0,
        centroids: 0,
    };
    let mut line = String::new();
    compare_frame(&mut r, &reference, &pose, 1, &mut line, &mut acc);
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
    let mut r =
        Renderer::new(shifted, Target::default_thesis(), RenderSettings::default()).unwrap();
    let mut acc = Agreement {
        worst_centroid: 0.0,
        worst_phase: 0.0,
        phases: 0,
        centroids: 0,
    };
    let mut line = String::new();
    compare_frame(&mut r, &reference, &pose, 1, &mut line, &mut acc);
    println!("camera shifted 0.5 px:{line}");
    assert!(
        acc.worst_centroid > 0.3,
        "a 0.5 px camera shift went unseen: {line}"
    );
}
