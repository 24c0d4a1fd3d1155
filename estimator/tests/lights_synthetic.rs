//! The light stage and the lights pose on frames the test draws from known poses,
//! with the faults of the held-out sets: a red object on the floor, a colour cast,
//! snow, a black frame, lights out of view, two targets in view.
// Axes and lights are compared index by index against parallel truth arrays.
#![allow(clippy::needless_range_loop)]

mod lights_common;

use estimator::pnp::solve_planar;
use estimator::{find_lights, Camera, Pose, Reason, RgbFrame, Target};
use lights_common::*;
use nalgebra::{Vector2, Vector3};

fn setup() -> (Camera, Target) {
    (Camera::default_eyecam(), Target::default_thesis())
}

/// Poses over the envelope of the held-out sets: 0.35 to 0.9 m, tilt to 30 degrees, any
/// yaw. Each looks at a point near the target centre from `distance` along its optical axis.
fn poses() -> Vec<Pose> {
    let (camera, target) = setup();
    [
        (0.6, 0.0, 0.0, 0.0, 0.0, 0.0),
        (0.38, 0.04, -0.03, 1.57, 0.01, -0.01),
        (0.9, -0.08, 0.06, -2.0, 0.03, 0.02),
        (0.55, 0.35, 0.0, 0.1, 0.0, 0.0),
        (0.5, 0.0, -0.52, 3.0, -0.01, 0.0),
        (0.7, -0.3, 0.3, 1.2, 0.0, 0.02),
        // The smallest lights of the envelope: far and steeply tilted.
        (0.9, 0.0, 0.52, -0.7, 0.0, 0.0),
        (0.9, -0.5, 0.1, 2.2, 0.0, 0.0),
    ]
    .iter()
    .map(|&(dist, r, p, y, dx, dy)| {
        let look_at = Vector3::new(0.1075 + dx, 0.1397 + dy, 0.0);
        let rot = Pose::from_rpy(Vector3::zeros(), r, p, y).rotation;
        let axis = rot * Vector3::z();
        let pose = Pose::new(look_at - axis * dist, rot);
        // The test's own premise: every light well inside the image.
        for px in true_pixels(&camera, &target, &pose) {
            assert!(
                camera.contains(&px, 15.0),
                "test pose {pose:?} puts a light at {px}"
            );
        }
        pose
    })
    .collect()
}

fn assert_correct(camera: &Camera, target: &Target, pose: &Pose, frame: &RgbFrame, what: &str) {
    let lights = find_lights(&frame.view().unwrap(), camera, target)
        .unwrap_or_else(|r| panic!("{what}: no lights ({r}) at {pose:?}"));
    let truth = true_pixels(camera, target, pose);
    for k in 0..5 {
        let d = (lights.pixels[k] - truth[k]).norm();
        assert!(d < 0.3, "{what}: light {k} off by {d:.3} px at {pose:?}");
    }
    let fit = solve_planar(camera, &target.light_positions(), &lights.pixels).unwrap();
    let dp = (fit.pose.position - pose.position).norm();
    assert!(dp < 0.01, "{what}: position off by {dp} m");
    assert!(fit.pose.angle_to(pose) < 0.01, "{what}: attitude off");
}

#[test]
fn clean_frames_give_the_true_lights_in_order() {
    let (camera, target) = setup();
    for pose in poses() {
        let frame = render(&camera, &pose, &lights(&target));
        assert_correct(&camera, &target, &pose, &frame, "clean");
    }
}

#[test]
fn colour_casts_do_not_move_the_lights() {
    let (camera, target) = setup();
    let casts = [
        ([1.3, 0.85, 0.7], [10.0, 0.0, 0.0]),
        ([0.7, 1.0, 1.4], [0.0, 5.0, 20.0]),
        ([0.6, 0.6, 0.6], [0.0, 0.0, 0.0]),
    ];
    for pose in poses() {
        for (gain, offset) in casts {
            let mut frame = render(&camera, &pose, &lights(&target));
            tint(&mut frame, gain, offset);
            assert_correct(&camera, &target, &pose, &frame, "tint");
        }
    }
}

#[test]
fn snow_makes_no_false_lights() {
    let (camera, target) = setup();
    let mut kept = 0;
    for (i, pose) in poses().iter().enumerate() {
        let mut frame = render(&camera, pose, &lights(&target));
        snow(&mut frame, 0.02, i as u64);
        assert_correct(&camera, &target, pose, &frame, "snow");
        // Coloured 2x2 flakes can land on a light (a 2 px light far away): then the
        // frame may be refused, or its lights be a little off, never grossly wrong.
        let mut frame = render(&camera, pose, &lights(&target));
        coloured_snow(&mut frame, 0.01, i as u64);
        if let Ok(l) = find_lights(&frame.view().unwrap(), &camera, &target) {
            let truth = true_pixels(&camera, &target, pose);
            for k in 0..5 {
                let d = (l.pixels[k] - truth[k]).norm();
                assert!(d < 1.5, "coloured snow: light {k} off by {d:.2} px");
            }
            assert!((l.fit.pose.position - pose.position).norm() < 0.01);
            kept += 1;
        }
    }
    assert!(
        kept * 4 >= 3 * poses().len(),
        "coloured snow: {kept} frames kept"
    );
}

#[test]
fn red_objects_on_the_floor_never_give_a_wrong_pose() {
    let (camera, target) = setup();
    let floor = -target.body.height;
    let mut found = 0;
    let mut total = 0;
    for pose in poses() {
        // Objects around the target on the floor, light-sized and larger.
        for &(x, y) in &[
            (-0.08, 0.1),
            (0.3, 0.05),
            (0.1, -0.09),
            (0.28, 0.32),
            (-0.05, -0.05),
        ] {
            for &radius in &[0.004, 0.006, 0.02] {
                let mut discs = lights(&target);
                discs.push(Disc {
                    centre: Vector2::new(x, y),
                    z: floor,
                    radius,
                    rgb: [230.0, 40.0, 40.0],
                });
                let frame = render(&camera, &pose, &discs);
                total += 1;
                match find_lights(&frame.view().unwrap(), &camera, &target) {
                    Ok(l) => {
                        let truth = true_pixels(&camera, &target, &pose);
                        for k in 0..5 {
                            let d = (l.pixels[k] - truth[k]).norm();
                            assert!(
                                d < 0.3,
                                "light {k} off by {d:.2} px, object at ({x}, {y}) r {radius}, {pose:?}"
                            );
                        }
                        found += 1;
                    }
                    Err(r) => assert!(
                        matches!(r, Reason::AmbiguousLights | Reason::NoLayoutMatch),
                        "{r}"
                    ),
                }
            }
        }
    }
    // The layout check should also keep most of these frames usable.
    assert!(found * 10 >= total * 9, "{found} of {total} frames kept");
}

#[test]
fn a_distractor_in_place_of_a_missing_light_is_refused() {
    let (camera, target) = setup();
    let pose = poses()[0];
    // Light E not lit; a red object on the floor near where it would be.
    let mut discs = lights(&target);
    discs.remove(4);
    discs.push(Disc {
        centre: Vector2::new(0.28, -0.06),
        z: -target.body.height,
        radius: 0.004,
        rgb: LIGHT_RGB,
    });
    let frame = render(&camera, &pose, &discs);
    let r = find_lights(&frame.view().unwrap(), &camera, &target);
    assert_eq!(r.err(), Some(Reason::NoLayoutMatch));
}

#[test]
fn black_frames_have_no_picture() {
    let (camera, target) = setup();
    let mut frame = RgbFrame::new(640, 480);
    assert_eq!(
        find_lights(&frame.view().unwrap(), &camera, &target).err(),
        Some(Reason::NoPicture)
    );
    // Dark sensor noise is still no picture.
    for (i, v) in frame.data.iter_mut().enumerate() {
        *v = ((i * 2654435761) >> 7) as u8 % 4;
    }
    assert_eq!(
        find_lights(&frame.view().unwrap(), &camera, &target).err(),
        Some(Reason::NoPicture)
    );
}

#[test]
fn missing_and_cut_lights_are_named() {
    let (camera, target) = setup();
    let pose = poses()[0];
    let mut discs = lights(&target);
    discs.remove(2);
    let frame = render(&camera, &pose, &discs);
    assert_eq!(
        find_lights(&frame.view().unwrap(), &camera, &target).err(),
        Some(Reason::TooFewLights)
    );
    // Slide the camera sideways until light `k` reaches column `limit`.
    let slide = |from: &Pose, k: usize, limit: f64| {
        let w = target.light_positions()[k];
        let step = from.rotation * Vector3::x() * 1e-4;
        let mut p = *from;
        for _ in 0..4000 {
            match project(&camera, &p, Vector3::new(w.x, w.y, 0.0)) {
                Some(px) if px.x < limit => p.position -= step,
                _ => break,
            }
        }
        p
    };
    let edge = camera.width() as f64 - 1.0;
    // Yawed so that E alone nears the right border. Half outside it, E is labelled from
    // the other four and flagged cut, its centroid left out of the fit.
    let look_at = Vector3::new(0.1075, 0.1397, 0.0);
    let rot = Pose::from_rpy(Vector3::zeros(), 0.0, 0.0, 0.5).rotation;
    let yawed = Pose::new(look_at - rot * Vector3::z() * 0.6, rot);
    let half_out = slide(&yawed, 4, edge);
    let frame = render(&camera, &half_out, &lights(&target));
    let set = find_lights(&frame.view().unwrap(), &camera, &target).expect("four whole lights");
    assert_eq!(set.cut, Some(4));
    let truth = true_pixels(&camera, &target, &half_out);
    for k in 0..4 {
        let d = (set.pixels[k] - truth[k]).norm();
        assert!(d < 0.3, "light {k} off by {d:.3} px");
    }
    let dp = (set.fit.pose.position - half_out.position).norm();
    assert!(dp < 0.01, "four-light pose off by {dp} m");
    // A light whose blurred rim just reaches the border is still measured: the
    // symmetric band finds its centre.
    let radius = camera.focal().0 * target.lights.radius / 0.6;
    let grazing = slide(&yawed, 4, edge - radius);
    let frame = render(&camera, &grazing, &lights(&target));
    let set = find_lights(&frame.view().unwrap(), &camera, &target).expect("lights");
    assert_eq!(set.cut, None);
    // Level, D and E reach the border together: with D half out, E is too; two cut
    // lights are too few to trust.
    let both = slide(&pose, 3, edge);
    let frame = render(&camera, &both, &lights(&target));
    assert_eq!(
        find_lights(&frame.view().unwrap(), &camera, &target).err(),
        Some(Reason::OutOfView)
    );
}

#[test]
fn two_targets_in_view_are_ambiguous() {
    let (camera, target) = setup();
    // High up, looking at the target and at a copy of it beside it.
    let pose = Pose::from_rpy(Vector3::new(0.25, 0.14, 0.9), 0.0, 0.0, 0.0);
    let mut discs = lights(&target);
    let copy: Vec<Disc> = lights(&target)
        .into_iter()
        .map(|mut d| {
            d.centre.x += 0.28;
            d
        })
        .collect();
    discs.extend(copy);
    let frame = render(&camera, &pose, &discs);
    assert_eq!(
        find_lights(&frame.view().unwrap(), &camera, &target).err(),
        Some(Reason::AmbiguousLights)
    );
}
