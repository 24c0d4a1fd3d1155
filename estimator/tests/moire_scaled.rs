//! The moire solver at larger sensor modes (1280x960, 1920x1440): the flight frames
//! upsampled by pixel replication, the camera scaled to match (`Camera::scaled_to`, with
//! the half-pixel shift replication introduces), lights projected from the truth. The
//! bars must hold at every size; the per-frame work stays about constant because the
//! blocks grow with the image.
mod moire_common;
use estimator::{Camera, MoireSolver, Observation, RgbFrame, Target};
use moire_common::*;
use std::time::Instant;

fn upsample(f: &RgbFrame, s: usize) -> RgbFrame {
    let mut out = RgbFrame::new(f.width * s, f.height * s);
    for y in 0..out.height {
        for x in 0..out.width {
            let i = 3 * ((y / s) * f.width + x / s);
            let o = 3 * (y * out.width + x);
            out.data[o..o + 3].copy_from_slice(&f.data[i..i + 3]);
        }
    }
    out
}

#[test]
fn larger_sensor_modes_meet_the_bars() {
    let Some(dir) = sample_dir("flight") else {
        return;
    };
    let base = Camera::default_eyecam();
    let target = Target::default_thesis();
    let rows: Vec<TruthRow> = read_truth(&dir)
        .into_iter()
        .filter(|r| r.kind == "good")
        .step_by(8)
        .collect();
    for s in [2usize, 3] {
        let scaled = base
            .scaled_to(base.width() * s as u32, base.height() * s as u32)
            .unwrap();
        // Replication puts original pixel centre u at s u + (s - 1) / 2.
        let shift = (s as f64 - 1.0) / 2.0;
        let (cu, cv) = scaled.principal_point();
        let cam = scaled
            .with_intrinsics(
                scaled.focal(),
                (cu + shift, cv + shift),
                scaled.distortion(),
            )
            .unwrap();
        let mut solver = MoireSolver::new(cam.clone(), target.clone());
        let mut rng = Lcg(17);
        let mut errs = Errors::default();
        for row in &rows {
            let frame = upsample(&read_png(&frame_path(&dir, row.frame)), s);
            let obs = Observation {
                cut: None,
                image: frame.view().unwrap(),
                lights: true_lights(&cam, &target, &row.pose, 0.05 * s as f64, &mut rng),
                lights_pose: perturbed(&row.pose, &mut rng),
                lights_rms_px: 0.05 * s as f64,
                t_ns: row.t_ns,
                motion: None,
            };
            errs.frames += 1;
            let t0 = Instant::now();
            let est = solver.solve(&obs, None);
            errs.moire_ns.push(t0.elapsed().as_nanos());
            match est {
                Ok(fix) => {
                    errs.valid += 1;
                    errs.add(&fix.pose, &row.pose);
                }
                Err(r) => errs.reasons.push((row.frame, r.to_string())),
            }
        }
        errs.print(&format!("flight at {}x{}", cam.width(), cam.height()));
        assert_eq!(errs.valid, errs.frames, "{}x", s);
        for k in 0..3 {
            assert!(
                errs.max[k] <= 0.5e-3,
                "{s}x: position error {:.3} mm",
                errs.max[k] * 1e3
            );
        }
        assert!(
            errs.max[3].to_degrees() <= 0.03 && errs.max[4].to_degrees() <= 0.03,
            "{s}x: tilt"
        );
        assert!(errs.max[5].to_degrees() <= 0.05, "{s}x: yaw");
    }
}
