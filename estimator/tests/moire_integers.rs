//! Integers without a reference, re-acquisition, and refusal: the moire solver fed the
//! sample frames with light observations built from the truth, so the seed's error can
//! be chosen. A seed off by more than the fine wrap (2.3 degrees of ray angle) must
//! still give the right pose or a refusal, never a 2 pi slip.
mod moire_common;
use estimator::{Camera, IntegerSource, MoireSolver, Observation, Pose, Reason, Target};
use moire_common::*;
use nalgebra::Vector3;

struct Set {
    frames: Vec<(TruthRow, estimator::RgbFrame)>,
}

fn load(set: &str, step: usize) -> Option<Set> {
    let dir = sample_dir(set)?;
    let frames = read_truth(&dir)
        .into_iter()
        .filter(|r| r.kind == "good")
        .step_by(step)
        .map(|r| {
            let f = read_png(&frame_path(&dir, r.frame));
            (r, f)
        })
        .collect();
    Some(Set { frames })
}

fn observe<'a>(
    row: &TruthRow,
    frame: &'a estimator::RgbFrame,
    seed: Pose,
    rng: &mut Lcg,
) -> Observation<'a> {
    let cam = Camera::default_eyecam();
    let target = Target::default_thesis();
    Observation {
        cut: None,
        image: frame.view().unwrap(),
        lights: true_lights(&cam, &target, &row.pose, 0.05, rng),
        lights_pose: seed,
        lights_rms_px: 0.05,
        t_ns: row.t_ns,
        motion: None,
    }
}

fn close(a: &Pose, b: &Pose) -> bool {
    (a.position - b.position).abs().max() < 0.5e-3 && a.angle_to(b).to_degrees() < 0.05
}

#[test]
fn a_seed_off_by_a_fine_wrap_is_not_a_slip() {
    let Some(set) = load("static", 2) else { return };
    let mut rng = Lcg(3);
    let (mut right, mut refused) = (0, 0);
    for (row, frame) in &set.frames {
        // Roll and pitch off by 1.2 degrees (over half the fine wrap: the lights alone
        // would pick the wrong fine integer), the position by what perspective couples.
        let (r, p, y) = row.pose.rpy();
        let d = 1.2f64.to_radians();
        let h = row.pose.position.z;
        let seed = Pose::from_rpy(
            row.pose.position + Vector3::new(-h * d, -h * d, 0.003),
            r + d,
            p + d,
            y,
        );
        let mut solver = MoireSolver::new(Camera::default_eyecam(), Target::default_thesis());
        match solver.solve(&observe(row, frame, seed, &mut rng), None) {
            Ok(fix) => {
                assert!(
                    close(&fix.pose, &row.pose),
                    "frame {}: a wrong pose from a far seed",
                    row.frame
                );
                assert_eq!(fix.integers, IntegerSource::SelfSeeded);
                right += 1;
            }
            Err(e) => {
                println!("frame {}: {e}", row.frame);
                refused += 1
            }
        }
    }
    println!("seed 1.2 deg off: {right} right, {refused} refused");
    // The coarse strips wrap at 10 degrees: such a seed is well inside their reach.
    // (a refusal may still come from the uncertainty gate on the highest frames)
    assert!(refused * 6 <= right, "{right} right, {refused} refused");
}

#[test]
fn a_seed_beyond_the_coarse_wrap_is_refused_or_right() {
    let Some(set) = load("static", 3) else { return };
    let mut rng = Lcg(5);
    for (row, frame) in &set.frames {
        let (r, p, y) = row.pose.rpy();
        let d = 6.0f64.to_radians();
        let seed = Pose::from_rpy(row.pose.position, r + d, p - d, y);
        let mut solver = MoireSolver::new(Camera::default_eyecam(), Target::default_thesis());
        if let Ok(fix) = solver.solve(&observe(row, frame, seed, &mut rng), None) {
            assert!(
                close(&fix.pose, &row.pose),
                "frame {}: wrong pose from a seed 6 deg off",
                row.frame
            );
        }
    }
}

#[test]
fn reacquisition_after_a_blackout_derives_the_integers_again() {
    let Some(set) = load("flight", 1) else { return };
    let mut rng = Lcg(11);
    let mut solver = MoireSolver::new(Camera::default_eyecam(), Target::default_thesis());
    let mut reacquired_after_gap = false;
    let mut refused = 0;
    // The first fix, and the first after any frame without one, must be a
    // re-acquisition with integers derived afresh; the others are tracked.
    let mut expect_reacquired = true;
    for (i, (row, frame)) in set.frames.iter().enumerate() {
        // A blackout of 20 frames (1 s) in the middle of the descent: no target seen.
        if (30..50).contains(&i) {
            solver.lose();
            expect_reacquired = true;
            continue;
        }
        let seed = perturbed(&row.pose, &mut rng);
        let fix = match solver.solve(&observe(row, frame, seed, &mut rng), None) {
            Ok(fix) => fix,
            Err(e) => {
                // The synthetic lights carry 0.05 px noise (five times the light
                // stage's): a frame whose lights then disagree with the fringes may be
                // refused as too loose, never given wrong.
                assert_eq!(e, Reason::WeakFringes, "frame {}", row.frame);
                refused += 1;
                expect_reacquired = true;
                continue;
            }
        };
        assert!(
            close(&fix.pose, &row.pose),
            "frame {}: wrong pose",
            row.frame
        );
        if expect_reacquired {
            assert!(
                fix.reacquired,
                "frame {}: first fix after no fix",
                row.frame
            );
            assert_eq!(fix.integers, IntegerSource::SelfSeeded);
            reacquired_after_gap |= i >= 50;
        } else {
            assert!(!fix.reacquired);
            assert_eq!(fix.integers, IntegerSource::Tracked, "frame {}", row.frame);
        }
        expect_reacquired = false;
    }
    assert!(reacquired_after_gap);
    // Measured: 4 of the 60 fixes refused (the windows' third-harmonic columns cost a
    // little precision at 0.05 px light noise); more means the solver got looser.
    assert!(refused <= 4, "{refused} frames refused");
}

#[test]
fn a_reference_only_seeds_the_acquisition() {
    let Some(set) = load("flight", 10) else {
        return;
    };
    let mut rng = Lcg(13);
    let mut solver = MoireSolver::new(Camera::default_eyecam(), Target::default_thesis());
    for (i, (row, frame)) in set.frames.iter().enumerate() {
        let seed = perturbed(&row.pose, &mut rng);
        let fix = solver
            .solve(&observe(row, frame, seed, &mut rng), Some(&row.pose))
            .unwrap();
        let expected = if i == 0 {
            IntegerSource::Reference
        } else {
            IntegerSource::SelfSeeded
        };
        // Frames here are 0.5 s apart: too far to track, so each is self-seeded again.
        assert_eq!(fix.integers, expected, "frame {}", row.frame);
        assert!(close(&fix.pose, &row.pose));
    }
}

#[test]
fn frames_that_do_not_fit_the_camera_are_refused() {
    let Some(set) = load("static", 24) else {
        return;
    };
    let (row, _) = &set.frames[0];
    let small = estimator::RgbFrame::new(320, 240);
    let mut rng = Lcg(1);
    let mut solver = MoireSolver::new(Camera::default_eyecam(), Target::default_thesis());
    let obs = observe(row, &small, row.pose, &mut rng);
    assert_eq!(solver.solve(&obs, None).unwrap_err(), Reason::BadFrame);
    // A black frame of the right size with plausible lights: no fringes, no pose.
    let black = estimator::RgbFrame::new(640, 480);
    let obs = observe(row, &black, row.pose, &mut rng);
    assert!(solver.solve(&obs, None).is_err());
    // Heavy snow over the real frame: a pose only if it is right.
    let (_, frame) = &set.frames[0];
    let mut snowy = frame.clone();
    let mut g = Lcg(99);
    for b in snowy.data.iter_mut() {
        if g.uniform() < 0.3 {
            *b = if g.uniform() < 0.5 { 0 } else { 255 };
        }
    }
    if let Ok(fix) = solver.solve(&observe(row, &snowy, row.pose, &mut rng), None) {
        assert!(close(&fix.pose, &row.pose), "a wrong pose on a snowy frame");
    }
}
