//! The moire solver on the sample frames with light observations built from the truth
//! (true centres + 0.1 px noise, twice what the light detector achieves, and a lights
//! pose off by up to ~5 mm / 0.3 degrees): the fringe side of the method in isolation.
//! With lights that noisy the height at 0.8 m is no longer good to 0.5 mm on every
//! frame; the uncertainty gate must then refuse those frames: every pose given meets
//! the bars.
mod moire_common;
use estimator::{Camera, MoireSolver, Observation, Target};
use moire_common::*;
use std::time::Instant;

fn run(set: &str, solver_camera: Camera, render_camera: &Camera, noise_px: f64) -> Option<Errors> {
    let dir = sample_dir(set)?;
    let target = Target::default_thesis();
    let mut solver = MoireSolver::new(solver_camera, target.clone());
    let mut rng = Lcg(7);
    let mut errs = Errors::default();
    for row in read_truth(&dir).iter().filter(|r| r.kind == "good") {
        let frame = read_png(&frame_path(&dir, row.frame));
        let lights = true_lights(render_camera, &target, &row.pose, noise_px, &mut rng);
        let obs = Observation {
            cut: None,
            image: frame.view().unwrap(),
            lights,
            lights_pose: perturbed(&row.pose, &mut rng),
            lights_rms_px: noise_px,
            t_ns: row.t_ns,
            motion: None,
        };
        errs.frames += 1;
        let t0 = Instant::now();
        let est = solver.solve(&obs, None);
        errs.solve_ns.push(t0.elapsed().as_nanos());
        match est {
            Ok(fix) => {
                errs.valid += 1;
                errs.add(&fix.pose, &row.pose);
                errs.add_faulted(&fix.pose, &row.pose);
                if std::env::var("MOIRE_VERBOSE").is_ok() {
                    let u = fix.uncertainty.unwrap();
                    let d = (fix.pose.position - row.pose.position) * 1e3;
                    println!("{} z {:.2} err {:+.3} {:+.3} {:+.3} mm sig {:.3} {:.3} {:.3} mm {:.4} {:.4} {:.4} deg", row.frame, row.pose.position.z, d.x, d.y, d.z,
                        u.position[0]*1e3, u.position[1]*1e3, u.position[2]*1e3, u.attitude[0].to_degrees(), u.attitude[1].to_degrees(), u.attitude[2].to_degrees());
                }
            }
            Err(r) => errs.reasons.push((row.frame, r.to_string())),
        }
    }
    Some(errs)
}

#[test]
fn noisy_lights_give_no_pose_beyond_the_bars() {
    for set in ["static", "flight"] {
        let cam = Camera::default_eyecam();
        let Some(e) = run(set, cam.clone(), &cam, 0.1) else {
            return;
        };
        e.print(set);
        // `add_faulted` counted every pose beyond the bars.
        assert_eq!(
            e.faulted_wrong, 0,
            "{set}: poses beyond the bars were given"
        );
        assert!(
            e.valid * 3 >= e.frames,
            "{set}: {}/{} valid",
            e.valid,
            e.frames
        );
    }
}
