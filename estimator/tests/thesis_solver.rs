//! `ThesisSolver` behaviour on frames rendered here from known poses: two square-wave
//! rulings per strip with the exact refraction of CONVENTIONS.md, supersampled, so the
//! truth is the pose the frame was drawn from. Checks accuracy up to 30 degrees of
//! tilt, integer seeding, the coarse-to-fine ladder, re-acquisition and refusals.
//!
//! Image-heavy: run with `cargo test --release -p estimator --test thesis_solver`.

use estimator::thesis::{ThesisSolver, X_FINE};
use estimator::{Camera, IntegerSource, Observation, Pose, Reason, RgbFrame, Target};
use nalgebra::{Point2, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Samples per pixel side: the rulings are square waves, so fewer alias their
/// harmonics onto the moire.
const SUPERSAMPLING: usize = 4;

/// Renders the target's four strips (and a plain body and floor) seen from `pose`.
fn render(camera: &Camera, target: &Target, pose: &Pose) -> RgbFrame {
    let (w, h) = (camera.width() as usize, camera.height() as usize);
    let mut frame = RgbFrame::new(w, h);
    let c = pose.position;
    let stack = target.stack;
    // Only pixels near the strips need rays; bound them by projecting the strips' corners.
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for g in &target.gratings {
        for (a, b) in [
            (g.start, g.band[0]),
            (g.start, g.band[1]),
            (g.end, g.band[0]),
            (g.end, g.band[1]),
        ] {
            let p = g.point(a, b);
            if let Some(px) = camera.project(&pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0))) {
                (u0, v0, u1, v1) = (u0.min(px.x), v0.min(px.y), u1.max(px.x), v1.max(px.y));
            }
        }
    }
    let clampi = |x: f64, hi: usize| (x.max(0.0) as usize).min(hi);
    let (u0, u1) = (clampi(u0 - 8.0, w - 1), clampi(u1 + 8.0, w - 1));
    let (v0, v1) = (clampi(v0 - 8.0, h - 1), clampi(v1 + 8.0, h - 1));
    frame.data.fill(70);
    for y in v0..=v1 {
        for x in u0..=u1 {
            let mut sum = 0.0;
            for k in 0..SUPERSAMPLING * SUPERSAMPLING {
                let (i, j) = (k % SUPERSAMPLING, k / SUPERSAMPLING);
                let dx = (i as f64 + 0.5) / SUPERSAMPLING as f64 - 0.5;
                let dy = (j as f64 + 0.5) / SUPERSAMPLING as f64 - 0.5;
                let ray = camera.pixel_ray(Point2::new(x as f64 + dx, y as f64 + dy));
                let d = pose.camera_to_target_dir(&ray);
                let p = c + d * (-c.z / d.z);
                let mut v = 70.0;
                for g in &target.gratings {
                    let (s, n) = g.strip_coords(p.xy());
                    if s < g.start || s > g.end || n < g.band[0] || n > g.band[1] {
                        continue;
                    }
                    let (cs, cn) = g.strip_coords(c.xy());
                    let rho = (s - cs).hypot(n - cn);
                    let delta = stack.displacement(rho / c.z) * (s - cs) / rho.max(1e-12);
                    let top = (2.0 * PI * (s - g.start) / g.wavelength).cos() >= 0.0;
                    let bottom = (2.0 * PI * (s + delta - g.start) / g.wavelength + g.phase_offset)
                        .cos()
                        >= 0.0;
                    v = if top && bottom { 230.0 } else { 25.0 };
                }
                sum += v;
            }
            let i = 3 * (y * w + x);
            frame.data[i..i + 3].fill((sum / (SUPERSAMPLING * SUPERSAMPLING) as f64) as u8);
        }
    }
    blur(&mut frame, (u0, u1), (v0, v1));
    frame
}

/// A [1 2 1] / 4 blur in both directions over a region: the lens blur every real camera
/// (and the samples' renderer) has, without which the fine rulings alias onto the moire
/// near h = f L (0.58 m) more than any camera shows.
fn blur(frame: &mut RgbFrame, (u0, u1): (usize, usize), (v0, v1): (usize, usize)) {
    let w = frame.width;
    let src = frame.data.clone();
    let at = |d: &[u8], x: usize, y: usize| d[3 * (y * w + x)] as u32;
    let mut tmp = src.clone();
    for y in v0..=v1 {
        for x in u0.max(1)..=u1.min(w - 2) {
            let v = (at(&src, x - 1, y) + 2 * at(&src, x, y) + at(&src, x + 1, y)) / 4;
            tmp[3 * (y * w + x)..3 * (y * w + x) + 3].fill(v as u8);
        }
    }
    for y in v0.max(1)..=v1.min(frame.height - 2) {
        for x in u0..=u1 {
            let v = (at(&tmp, x, y - 1) + 2 * at(&tmp, x, y) + at(&tmp, x, y + 1)) / 4;
            frame.data[3 * (y * w + x)..3 * (y * w + x) + 3].fill(v as u8);
        }
    }
}

/// A camera at `position` looking at the target's centre, `up` setting the heading.
fn looking_at_centre(position: Vector3<f64>, up: Vector3<f64>) -> Pose {
    let centre = Vector3::new(0.1075, 0.1397, 0.0);
    Pose::new(
        position,
        UnitQuaternion::face_towards(&(centre - position), &up),
    )
}

/// The observation the light stage would hand over: true light centres, and a lights
/// pose off along the roll/X ambiguity (0.3 degrees of roll, the matching X).
fn observe<'a>(
    camera: &Camera,
    target: &Target,
    pose: &Pose,
    frame: &'a RgbFrame,
    t_ns: u64,
) -> Observation<'a> {
    let lights = target.light_positions().map(|p| {
        camera
            .project(&pose.target_to_camera(&Vector3::new(p.x, p.y, 0.0)))
            .expect("lights in front of the camera")
    });
    let (r, p, y) = pose.rpy();
    let dr = 0.3f64.to_radians();
    let off = pose.position + Vector3::new(-pose.position.z * dr, 0.0, 0.002);
    Observation {
        cut: None,
        image: frame.view().expect("frame"),
        lights,
        lights_pose: Pose::from_rpy(off, r + dr, p, y),
        lights_rms_px: 0.1,
        t_ns,
        motion: None,
    }
}

fn fine_period(h: f64) -> f64 {
    1.0712 * 0.001111 * h / 0.0297
}

#[test]
fn tilted_poses_to_30_degrees_are_recovered_to_a_millimetre() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let c = Vector3::new(0.1075, 0.1397, 0.0);
    let poses = [
        Pose::from_rpy(c + Vector3::new(0.0, 0.0, 0.60), 0.0, 0.0, 0.0),
        // Tilts of about 17, 23, 28 and 30 degrees, headings all round.
        looking_at_centre(
            c + Vector3::new(0.12, 0.08, 0.48),
            Vector3::new(0.3, -1.0, 0.0),
        ),
        looking_at_centre(
            c + Vector3::new(-0.15, 0.16, 0.52),
            Vector3::new(1.0, 0.4, 0.0),
        ),
        looking_at_centre(
            c + Vector3::new(0.0, -0.32, 0.60),
            Vector3::new(-1.0, 0.2, 0.0),
        ),
        looking_at_centre(
            c + Vector3::new(0.26, 0.0, 0.45),
            Vector3::new(0.0, 1.0, 0.0),
        ),
        looking_at_centre(
            c + Vector3::new(-0.11, -0.09, 0.36),
            Vector3::new(-0.6, -1.0, 0.0),
        ),
        looking_at_centre(
            c + Vector3::new(0.2, 0.2, 0.82),
            Vector3::new(0.7, 0.7, 0.0),
        ),
    ];
    let mut tilts = Vec::new();
    for (i, truth) in poses.iter().enumerate() {
        let frame = render(&camera, &target, truth);
        let obs = observe(&camera, &target, truth, &frame, i as u64 * 1_000_000_000);
        let fix = solver
            .solve(&obs, Some(truth))
            .unwrap_or_else(|r| panic!("pose {i}: {r}"));
        assert_eq!(
            fix.integers,
            IntegerSource::Reference,
            "pose {i}: each is a new acquisition"
        );
        let e = fix.pose.position - truth.position;
        assert!(
            e.x.abs() < 1e-3 && e.y.abs() < 1e-3 && e.z.abs() < 2e-3,
            "pose {i}: {e:?}"
        );
        let angle = fix.pose.angle_to(truth).to_degrees();
        assert!(angle < 0.15, "pose {i}: attitude off by {angle} deg");
        let (r, p, _) = truth.rpy();
        tilts.push(r.hypot(p).to_degrees());
    }
    // The set does reach the tilts it claims to.
    assert!(
        tilts.iter().cloned().fold(0.0, f64::max) > 28.0,
        "{tilts:?}"
    );
}

#[test]
fn descent_is_tracked_through_many_fringes_without_a_slip() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    // 0.8 m to 0.4 m in 16 frames while drifting 1.5 cm a frame: the fine phase at the
    // strip starts moves by more than half a fringe between frames.
    for k in 0..16 {
        let t = k as f64;
        let truth = Pose::from_rpy(
            Vector3::new(0.06 + 0.015 * t, 0.20 - 0.008 * t, 0.8 - 0.025 * t),
            0.05 * (0.4 * t).sin(),
            0.04 * (0.3 * t).cos(),
            0.1,
        );
        let frame = render(&camera, &target, &truth);
        let obs = observe(&camera, &target, &truth, &frame, k * 50_000_000);
        let fix = solver
            .solve(&obs, Some(&truth))
            .unwrap_or_else(|r| panic!("frame {k}: {r}"));
        let want = if k == 0 {
            IntegerSource::Reference
        } else {
            IntegerSource::Tracked
        };
        assert_eq!(fix.integers, want, "frame {k}");
        assert_eq!(fix.reacquired, k == 0);
        let e = fix.pose.position - truth.position;
        assert!(e.xy().norm() < 1e-3, "frame {k}: {e:?}");
    }
}

#[test]
fn reference_a_fringe_off_is_put_right_by_the_coarse_strip() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let truth = Pose::from_rpy(Vector3::new(0.09, 0.15, 0.5), 0.04, -0.03, 0.2);
    let frame = render(&camera, &target, &truth);
    let obs = observe(&camera, &target, &truth, &frame, 0);
    let mut reference = truth;
    reference.position.x += fine_period(0.5);
    let fix = solver.solve(&obs, Some(&reference)).expect("fix");
    assert!((fix.pose.position - truth.position).norm() < 1e-3);
    assert_eq!(solver.diagnostics().unwrap().corrected[X_FINE].abs(), 1);
}

#[test]
fn lights_and_reference_half_a_coarse_fringe_off_are_a_conflict_not_a_slip() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let truth = Pose::from_rpy(Vector3::new(0.09, 0.15, 0.5), 0.0, 0.0, 0.0);
    let frame = render(&camera, &target, &truth);
    let mut obs = observe(&camera, &target, &truth, &frame, 0);
    let coarse_period = 1.0712 * 0.005 * 0.5 / 0.0297;
    obs.lights_pose.position.x = truth.position.x + 0.5 * coarse_period;
    let reference = obs.lights_pose;
    assert_eq!(
        solver.solve(&obs, Some(&reference)),
        Err(Reason::IntegerConflict)
    );
    assert!(!solver.is_tracking());
}

#[test]
fn loss_and_jumps_reseed_from_the_reference() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let a = Pose::from_rpy(Vector3::new(0.10, 0.14, 0.55), 0.02, 0.01, 0.0);
    let b = Pose::from_rpy(Vector3::new(0.10, 0.14, 0.40), -0.05, 0.04, 0.3);
    let (fa, fb) = (render(&camera, &target, &a), render(&camera, &target, &b));
    let run = |s: &mut ThesisSolver, p: &Pose, f: &RgbFrame, t: u64| {
        let fix = s
            .solve(&observe(&camera, &target, p, f, t), Some(p))
            .expect("fix");
        let e = fix.pose.position - p.position;
        assert!(e.norm() < 1e-3, "t {t}: {e:?}");
        (fix.integers, fix.reacquired)
    };
    assert_eq!(
        run(&mut solver, &a, &fa, 0),
        (IntegerSource::Reference, true)
    );
    assert_eq!(
        run(&mut solver, &a, &fa, 50_000_000),
        (IntegerSource::Tracked, false)
    );
    solver.lose();
    assert_eq!(
        run(&mut solver, &a, &fa, 100_000_000),
        (IntegerSource::Reference, true)
    );
    // 15 cm in one frame interval: a new acquisition, not a huge unwrap.
    assert_eq!(
        run(&mut solver, &b, &fb, 150_000_000),
        (IntegerSource::Reference, true)
    );
    // A long gap, too.
    assert_eq!(
        run(&mut solver, &b, &fb, 2_000_000_000),
        (IntegerSource::Reference, true)
    );
}

#[test]
fn without_a_reference_the_lights_seed_the_integers() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let truth = Pose::from_rpy(Vector3::new(0.12, 0.11, 0.65), 0.08, -0.06, -0.5);
    let frame = render(&camera, &target, &truth);
    let obs = observe(&camera, &target, &truth, &frame, 0);
    let fix = solver.solve(&obs, None).expect("fix");
    assert_eq!(
        (fix.integers, fix.reacquired),
        (IntegerSource::SelfSeeded, true)
    );
    assert!((fix.pose.position - truth.position).norm() < 1e-3);
    // With neither a reference nor a usable lights pose there is nothing to seed from.
    solver.lose();
    let mut obs = obs;
    obs.lights_pose.position.x = f64::NAN;
    assert_eq!(solver.solve(&obs, None), Err(Reason::NotSeeded));
}

#[test]
fn bad_inputs_are_refused_with_a_reason() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let mut solver = ThesisSolver::new(camera.clone(), target.clone());
    let truth = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.0, 0.0, 0.0);
    // No fringes: a flat frame where the target should be.
    let mut flat = RgbFrame::new(640, 480);
    flat.data.fill(120);
    let obs = observe(&camera, &target, &truth, &flat, 0);
    assert_eq!(solver.solve(&obs, Some(&truth)), Err(Reason::WeakFringes));
    // A frame of another size than the camera's.
    let small = RgbFrame::new(320, 240);
    let mut obs = observe(&camera, &target, &truth, &flat, 0);
    obs.image = small.view().unwrap();
    assert_eq!(solver.solve(&obs, Some(&truth)), Err(Reason::BadFrame));
    // Dots that are not the light layout (two swapped), or not numbers.
    let frame = render(&camera, &target, &truth);
    let mut obs = observe(&camera, &target, &truth, &frame, 0);
    obs.lights.swap(0, 3);
    assert_eq!(solver.solve(&obs, Some(&truth)), Err(Reason::FitFailed));
    obs.lights[2] = Point2::new(f64::INFINITY, 0.0);
    assert_eq!(solver.solve(&obs, Some(&truth)), Err(Reason::FitFailed));
    // A camera far off the target: the strips are out of the image.
    let far = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.0, 0.0, 0.0);
    let mut obs = observe(&camera, &target, &far, &frame, 0);
    for p in obs.lights.iter_mut() {
        p.x += 400.0;
    }
    assert_eq!(solver.solve(&obs, Some(&far)), Err(Reason::OutOfView));
}
