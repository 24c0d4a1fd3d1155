//! The light stage and the lights pose on the shared sample frames, against truth.csv.
//!
//! Truth is independent of this code: the samples were rendered by another ray tracer,
//! and the true light centres are the target file's light positions projected through
//! the camera model with the true pose. Bars: centroids within 0.3 px of the projected
//! truth; pose errors no worse than OpenCV's solvePnP on the same five lights.
// Axes and lights are compared index by index against parallel truth arrays.
#![allow(clippy::needless_range_loop)]

use estimator::pnp::{solve_planar, wrap_angle};
use estimator::records::{list_frames, read_png, read_truth, FrameKind};
use estimator::{find_lights, Camera, Target};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

fn samples() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/samples");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared/samples not found");
        None
    }
}

/// Per-axis maximum absolute errors: x, y, z (m), roll, pitch, yaw (rad).
#[derive(Default, Debug)]
struct Errors {
    max: [f64; 6],
    centroid_max: f64,
    centroid_sq: f64,
    centroid_n: usize,
    fit_max_px: f64,
    frames: usize,
}

fn run_set(name: &str) -> Option<Errors> {
    let dir = samples()?.join(name);
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let truth = read_truth(&dir.join("truth.csv")).expect("truth.csv");
    let frames = list_frames(&dir).expect("frames");
    assert_eq!(frames.len(), truth.len(), "{name}: one truth row per frame");
    let world = target.light_positions();
    let mut e = Errors::default();
    for ((n, path), t) in frames.iter().zip(&truth) {
        assert_eq!(*n, t.frame);
        if t.kind != FrameKind::Good {
            continue;
        }
        let frame = read_png(path).expect("sample frame decodes");
        let lights = find_lights(&frame.view().unwrap(), &camera, &target)
            .unwrap_or_else(|r| panic!("{name} frame {n}: no lights ({r})"));
        for (k, w) in world.iter().enumerate() {
            let truth_px = camera
                .project(&t.pose.target_to_camera(&Vector3::new(w.x, w.y, 0.0)))
                .unwrap();
            let d = (lights.pixels[k] - truth_px).norm();
            e.centroid_max = e.centroid_max.max(d);
            e.centroid_sq += d * d;
            e.centroid_n += 1;
        }
        let fit = solve_planar(&camera, &world, &lights.pixels).expect("pnp");
        e.fit_max_px = e.fit_max_px.max(fit.max_px);
        let dp = fit.pose.position - t.pose.position;
        let (r, p, y) = fit.pose.rpy();
        let (tr, tp, ty) = t.pose.rpy();
        let errs = [
            dp.x,
            dp.y,
            dp.z,
            wrap_angle(r - tr),
            wrap_angle(p - tp),
            wrap_angle(y - ty),
        ];
        for (m, v) in e.max.iter_mut().zip(errs) {
            *m = m.max(v.abs());
        }
        e.frames += 1;
    }
    eprintln!(
        "{name}: {} frames; centroid error max {:.3} px, rms {:.3} px; largest fit residual {:.3} px; pose max error \
         x {:.2} mm, y {:.2} mm, z {:.2} mm, roll {:.3} deg, pitch {:.3} deg, yaw {:.3} deg",
        e.frames,
        e.centroid_max,
        (e.centroid_sq / e.centroid_n.max(1) as f64).sqrt(),
        e.fit_max_px,
        e.max[0] * 1e3,
        e.max[1] * 1e3,
        e.max[2] * 1e3,
        e.max[3].to_degrees(),
        e.max[4].to_degrees(),
        e.max[5].to_degrees()
    );
    Some(e)
}

/// OpenCV solvePnP's worst errors on the same five lights (static + flight samples).
const BAR_MM_DEG: [f64; 6] = [4.9, 3.6, 0.7, 0.33, 0.26, 0.07];

fn assert_bars(name: &str, e: &Errors) {
    assert!(e.frames > 0, "{name}: no good frames");
    assert!(
        e.centroid_max < 0.3,
        "{name}: centroid error {:.3} px",
        e.centroid_max
    );
    for k in 0..6 {
        let got = if k < 3 {
            e.max[k] * 1e3
        } else {
            e.max[k].to_degrees()
        };
        assert!(
            got <= BAR_MM_DEG[k],
            "{name}: axis {k} error {got:.3} above {}",
            BAR_MM_DEG[k]
        );
    }
}

#[test]
fn static_samples_meet_the_bars() {
    if let Some(e) = run_set("static") {
        assert_bars("static", &e);
    }
}

#[test]
fn flight_samples_meet_the_bars() {
    if let Some(e) = run_set("flight") {
        assert_bars("flight", &e);
    }
}
