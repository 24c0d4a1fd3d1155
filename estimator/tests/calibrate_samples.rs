//! Calibration round trip on the samples: start from a target file whose phase offsets
//! are wrong by up to 1.5 rad and whose k are a percent off, calibrate against the
//! reference poses of the static set, and check the fitted values come back to the
//! target the frames were rendered with (psi = 0, the stack's exact k); then the moire
//! method on the flight set with the calibrated file meets the bars.
mod moire_common;
use estimator::calibrate::Calibrator;
use estimator::light::LightFinder;
use estimator::pnp::solve_planar;
use estimator::{Camera, MoireSolver, Observation, Target};
use moire_common::*;

fn miscalibrated() -> Target {
    let mut t = Target::default_thesis();
    let wrong = [
        ("x-fine", 1.5, 1.01),
        ("y-fine", -1.5, 0.99),
        ("x-coarse", 1.2, 1.0),
        ("y-coarse", -0.9, 1.0),
    ];
    for (name, psi, k) in wrong {
        let g = t.gratings.iter_mut().find(|g| g.name == name).unwrap();
        g.phase_offset = psi;
        g.k *= k;
    }
    t
}

#[test]
fn wrong_offsets_and_k_come_back() {
    let Some(dir) = sample_dir("static") else {
        return;
    };
    let cam = Camera::default_eyecam();
    let mut cal = Calibrator::new(cam, miscalibrated());
    for row in read_truth(&dir).iter().filter(|r| r.kind == "good") {
        let frame = read_png(&frame_path(&dir, row.frame));
        cal.add_frame(&frame.view().unwrap(), &row.pose);
    }
    let (target, report) = cal.solve().unwrap();
    let k0 = Target::default_thesis().stack.nominal_k();
    for s in &report {
        println!(
            "{}: {} windows, k {:.4} -> {:.4}, psi {:+.3} -> {:+.4} rad, rms {:.3} -> {:.3} rad",
            s.name,
            s.windows,
            s.k_before,
            s.k_after,
            s.psi_before,
            s.psi_after,
            s.rms_before,
            s.rms_after
        );
        assert!(
            s.psi_after.abs() < 0.05,
            "{}: psi {:.3}",
            s.name,
            s.psi_after
        );
        assert!(
            s.rms_after < s.rms_before,
            "{}: residuals did not shrink",
            s.name
        );
        let k_tol = if s.name.contains("fine") { 0.002 } else { 0.01 };
        assert!(
            (s.k_after / k0 - 1.0).abs() < k_tol,
            "{}: k {:.4} vs {k0:.4}",
            s.name,
            s.k_after
        );
    }
    // The written file reads back as the same target.
    let back = Target::from_toml_str(&target.to_toml_string()).unwrap();
    assert_eq!(back, target);
}

/// Lights + moire on a set; (valid, frames, wrong poses, max position error m).
fn fly(set: &str, target: &Target) -> Option<(usize, usize, usize, f64, f64)> {
    let dir = sample_dir(set)?;
    let cam = Camera::default_eyecam();
    let mut finder = LightFinder::default();
    let mut solver = MoireSolver::new(cam.clone(), target.clone());
    let (mut valid, mut frames, mut wrong, mut max_pos, mut max_ang) = (0, 0, 0, 0.0f64, 0.0f64);
    for row in read_truth(&dir).iter().filter(|r| r.kind == "good") {
        frames += 1;
        let frame = read_png(&frame_path(&dir, row.frame));
        let image = frame.view().unwrap();
        let Ok(lights) = finder.find(&image, &cam, target) else {
            continue;
        };
        let Some(fit) = solve_planar(&cam, &target.light_positions(), &lights.pixels) else {
            continue;
        };
        let obs = Observation {
            cut: None,
            image,
            lights: lights.pixels,
            lights_pose: fit.pose,
            lights_rms_px: fit.rms_px,
            t_ns: row.t_ns,
            motion: None,
        };
        if let Ok(fix) = solver.solve(&obs, None) {
            valid += 1;
            let e = (fix.pose.position - row.pose.position).abs().max();
            let a = fix.pose.angle_to(&row.pose);
            max_pos = max_pos.max(e);
            max_ang = max_ang.max(a);
            if e > 0.5e-3 || a.to_degrees() > 0.03 {
                wrong += 1;
            }
        }
    }
    Some((valid, frames, wrong, max_pos, max_ang))
}

#[test]
fn a_misaligned_file_gives_no_wrong_pose_and_calibration_restores_the_bars() {
    let Some(dir) = sample_dir("static") else {
        return;
    };
    let bad = miscalibrated();
    let Some((valid, frames, wrong, _, _)) = fly("flight", &bad) else {
        return;
    };
    println!("flight with the miscalibrated file: {valid}/{frames} valid, {wrong} wrong");
    assert_eq!(
        wrong, 0,
        "a miscalibrated target must be refused, not trusted"
    );
    let mut cal = Calibrator::new(Camera::default_eyecam(), bad);
    for row in read_truth(&dir).iter().filter(|r| r.kind == "good") {
        cal.add_frame(
            &read_png(&frame_path(&dir, row.frame)).view().unwrap(),
            &row.pose,
        );
    }
    let (fixed, _) = cal.solve().unwrap();
    let (valid, frames, wrong, max_pos, max_ang) = fly("flight", &fixed).unwrap();
    println!(
        "flight with the calibrated file: {valid}/{frames} valid, max position error {:.3} mm, attitude {:.4} deg",
        max_pos * 1e3,
        max_ang.to_degrees()
    );
    assert_eq!(wrong, 0);
    assert!(valid as f64 >= 0.995 * frames as f64, "{valid}/{frames}");
}
