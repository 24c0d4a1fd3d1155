//! The `moire` method on the shared sample sets, with the real light stage in front:
//! the product's claim, asserted against truth.csv. Bars (no reference at all):
//! X, Y, Z within 0.5 mm, roll and pitch within 0.03 degrees, yaw within 0.05 degrees,
//! at least 99.5 % of good frames valid; with a camera file a percent off, X, Y, Z
//! within 0.5 mm and angles within 0.3 degrees.
mod moire_common;
use estimator::light::LightFinder;
use estimator::moire::MoireConfig;
use estimator::pnp::solve_planar;
use estimator::{Camera, MoireSolver, Observation, Target};
use moire_common::*;
use std::time::Instant;

/// Runs a set through lights + moire; `solver_camera` is the file the estimator holds.
fn run(set: &str, solver_camera: &Camera) -> Option<Errors> {
    run_with(set, solver_camera, MoireConfig::default())
}

fn run_with(set: &str, solver_camera: &Camera, config: MoireConfig) -> Option<Errors> {
    let dir = sample_dir(set)?;
    let target = Target::default_thesis();
    let mut finder = LightFinder::default();
    let mut solver = MoireSolver::with_config(solver_camera.clone(), target.clone(), config);
    let mut errs = Errors::default();
    let verbose = std::env::var("MOIRE_VERBOSE").is_ok();
    for row in read_truth(&dir) {
        let frame = read_png(&frame_path(&dir, row.frame));
        let image = frame.view().unwrap();
        let t0 = Instant::now();
        let est = finder
            .find(&image, solver_camera, &target)
            .and_then(|lights| {
                let fit = solve_planar(solver_camera, &target.light_positions(), &lights.pixels)
                    .ok_or(estimator::Reason::FitFailed)?;
                let obs = Observation {
                    cut: None,
                    image,
                    lights: lights.pixels,
                    lights_pose: fit.pose,
                    lights_rms_px: fit.rms_px,
                    t_ns: row.t_ns,
                    motion: None,
                };
                let t1 = Instant::now();
                let est = solver.solve(&obs, None);
                errs.moire_ns.push(t1.elapsed().as_nanos());
                est
            });
        errs.solve_ns.push(t0.elapsed().as_nanos());
        if row.kind != "good" {
            // A faulted frame may give no pose, never a wrong one.
            if let Ok(fix) = est {
                errs.add_faulted(&fix.pose, &row.pose);
            }
            continue;
        }
        errs.frames += 1;
        match est {
            Ok(fix) => {
                errs.valid += 1;
                errs.add(&fix.pose, &row.pose);
                if verbose {
                    let d = (fix.pose.position - row.pose.position) * 1e3;
                    let u = fix.uncertainty.unwrap();
                    let (r1, p1, y1) = fix.pose.rpy();
                    let (r0, p0, y0) = row.pose.rpy();
                    println!(
                        "{} z {:.2} err {:+.3} {:+.3} {:+.3} mm {:+.4} {:+.4} {:+.4} deg | sigma {:.3} {:.3} {:.3} mm {:.4} {:.4} {:.4} deg {:?}",
                        row.frame, row.pose.position.z, d.x, d.y, d.z,
                        (r1 - r0).to_degrees(), (p1 - p0).to_degrees(), (y1 - y0).to_degrees(),
                        u.position[0] * 1e3, u.position[1] * 1e3, u.position[2] * 1e3,
                        u.attitude[0].to_degrees(), u.attitude[1].to_degrees(), u.attitude[2].to_degrees(), fix.integers
                    );
                }
            }
            Err(r) => {
                solver.lose();
                errs.reasons.push((row.frame, r.to_string()))
            }
        }
    }
    Some(errs)
}

fn assert_bars(e: &Errors, set: &str, pos: f64, tilt_deg: f64, yaw_deg: f64, min_valid: f64) {
    for k in 0..3 {
        assert!(
            e.max[k] <= pos,
            "{set}: position error {:.3} mm on axis {k}",
            e.max[k] * 1e3
        );
    }
    assert!(
        e.max[3].to_degrees() <= tilt_deg,
        "{set}: roll error {:.4} deg",
        e.max[3].to_degrees()
    );
    assert!(
        e.max[4].to_degrees() <= tilt_deg,
        "{set}: pitch error {:.4} deg",
        e.max[4].to_degrees()
    );
    assert!(
        e.max[5].to_degrees() <= yaw_deg,
        "{set}: yaw error {:.4} deg",
        e.max[5].to_degrees()
    );
    assert!(
        e.valid as f64 >= min_valid * e.frames as f64,
        "{set}: only {}/{} frames valid",
        e.valid,
        e.frames
    );
    assert!(
        e.faulted_wrong == 0,
        "{set}: {} wrong poses on faulted frames",
        e.faulted_wrong
    );
}

#[test]
fn samples_meet_the_bars() {
    let cam = Camera::default_eyecam();
    let mut results = Vec::new();
    for set in ["static", "flight"] {
        let Some(e) = run(set, &cam) else { return };
        e.print(set);
        results.push((set, e));
    }
    for (set, e) in &results {
        assert_bars(e, set, 0.5e-3, 0.03, 0.05, 0.995);
    }
}

/// The shipped camera with focal length, principal point and k1 a percent off.
fn camera_a_percent_off() -> Camera {
    let cam = Camera::default_eyecam();
    let (fx, fy) = cam.focal();
    let (cu, cv) = cam.principal_point();
    let mut d = cam.distortion();
    d.k1 *= 1.01;
    cam.with_intrinsics((fx * 1.01, fy * 1.01), (cu * 1.01, cv * 0.99), d)
        .unwrap()
}

/// The frames were rendered with the shipped camera; the estimator is handed a file a
/// percent off in focal length, principal point and k1. Every frame tests the file:
/// those that contradict it are fitted with the lens free under what was learnt of it
/// so far, their uncertainty including the lens's, and the lens is learnt over frames.
/// A frame from 0.3-0.5 m fixes the focal length to about 0.05 %, so the static set
/// (which starts low) is valid almost from its first frame; from 0.85 m one frame fixes
/// it to only 0.1 % (0.9 mm of height), so the flight's opening hover is refused until
/// enough views are in (about 35 frames).
#[test]
fn a_camera_file_a_percent_off_keeps_the_position() {
    let off = camera_a_percent_off();
    let mut results = Vec::new();
    for set in ["static", "flight"] {
        let Some(e) = run(set, &off) else { return };
        e.print(&format!("{set} (camera file 1 % off)"));
        results.push((set, e));
    }
    for (set, e) in &results {
        let min_valid = if *set == "static" { 0.9 } else { 0.5 };
        assert_bars(e, set, 0.5e-3, 0.3, 0.3, min_valid);
    }
}

/// With lens learning off, a file a percent off is never trusted blindly: held to the
/// file, the height would be a percent off (4 to 8 mm); every frame whose fringes
/// contradict the file is refused instead, and any pose given meets the bars.
#[test]
fn a_camera_file_a_percent_off_without_learning_gives_no_wrong_pose() {
    let mut config = MoireConfig::default();
    config.lens.learn = false;
    for set in ["static", "flight"] {
        let Some(e) = run_with(set, &camera_a_percent_off(), config) else {
            return;
        };
        e.print(&format!("{set} (camera file 1 % off, no learning)"));
        assert_bars(&e, set, 0.5e-3, 0.3, 0.3, 0.0);
    }
}

#[test]
fn a_frame_refused_before_the_solver_leaves_no_stale_report() {
    let Some(dir) = sample_dir("flight") else {
        return;
    };
    let mut est = estimator::Estimator::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        estimator::Method::Moire,
        Default::default(),
    );
    let frame = read_png(&frame_path(&dir, 40));
    assert!(est.estimate(&frame.view().unwrap(), 0, None).is_ok());
    let report = |e: &estimator::Estimator| e.moire().unwrap().report().windows.len();
    assert!(report(&est) > 0);
    // A black frame: the light stage refuses it, the solver never runs.
    let black = estimator::RgbFrame::new(frame.width, frame.height);
    assert_eq!(
        est.estimate(&black.view().unwrap(), 50_000_000, None).err(),
        Some(estimator::Reason::NoPicture)
    );
    assert_eq!(report(&est), 0);
}
