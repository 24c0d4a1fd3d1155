//! The renderer against the physics it models, with the known pose as truth
//! (no reference frames needed): lights where the camera model projects them, moire
//! phase where the exact refraction model puts it, faults that do what they say.

mod render_support;

use capture::render::{Fault, FrameKind, RedBlob, RenderSettings, Renderer};
use estimator::{Camera, Pose, RgbFrame, Target};
use nalgebra::Vector3;
use rand::SeedableRng;
use render_support::{light_window, red_centroid, strip_phase, wrap};

fn renderer(target: Target) -> Renderer {
    Renderer::new(Camera::default_eyecam(), target, RenderSettings::default()).unwrap()
}

fn poses() -> Vec<Pose> {
    vec![
        Pose::from_rpy(Vector3::new(0.1075, 0.1397, 0.6), 0.0, 0.0, 0.0),
        Pose::from_rpy(Vector3::new(0.12, 0.13, 0.35), 0.06, -0.04, 0.1),
        Pose::from_rpy(Vector3::new(0.05, 0.2, 0.8), -0.15, 0.1, -0.3),
        Pose::from_rpy(Vector3::new(0.2, 0.05, 0.5), 0.3, 0.2, 0.5),
    ]
}

#[test]
fn lights_appear_where_the_camera_model_projects_them() {
    let target = Target::default_thesis();
    let mut r = renderer(target.clone());
    let cam = Camera::default_eyecam();
    let mut seen = 0;
    for (i, pose) in poses().iter().enumerate() {
        let frame = r.render(pose, &Fault::None, i as u64).unwrap();
        let img = frame.view().unwrap();
        for light in 0..5 {
            let Some((c, win)) = light_window(&cam, &target, pose, light) else {
                continue;
            };
            let got = red_centroid(&img, c, win).expect("a red light");
            let err = (got - c).norm();
            assert!(
                err < 0.15,
                "pose {i} light {light}: centroid {got} vs projection {c} ({err:.3} px)"
            );
            seen += 1;
        }
    }
    assert!(seen >= 15, "only {seen} lights in view");
}

#[test]
fn moire_phase_follows_the_ruling_offset() {
    // Brightness peaks where 2 pi delta / L + psi = 0: fitting against the offset-free
    // phase must return -psi, for every strip, pose and offset.
    let cam = Camera::default_eyecam();
    for psi in [0.0, 1.0, -2.0, 2.9] {
        let mut target = Target::default_thesis();
        for g in &mut target.gratings {
            g.phase_offset = psi;
        }
        let mut r = renderer(target.clone());
        for (i, pose) in poses().iter().take(3).enumerate() {
            let frame = r.render(pose, &Fault::None, 7).unwrap();
            let img = frame.view().unwrap();
            for g in &target.gratings {
                let Some(phase) = strip_phase(&img, &cam, &target, g, pose, 0.0) else {
                    continue;
                };
                let err = wrap(phase + psi);
                assert!(
                    err.abs() < 0.12,
                    "psi {psi} pose {i} {}: fitted {phase:.3} ({err:+.3} rad)",
                    g.name
                );
            }
        }
    }
}

#[test]
fn refraction_through_the_acrylic_is_modelled() {
    // Rendered through a stack without acrylic (n = 1), the moire is stretched by k:
    // fitted with the acrylic model it is far off, while the renderer's own acrylic
    // frame fits: the renderer does refract.
    let cam = Camera::default_eyecam();
    let pose = Pose::from_rpy(Vector3::new(0.0, 0.2, 0.45), 0.15, 0.0, 0.0);
    let target = Target::default_thesis();
    let mut air = target.clone();
    air.stack.acrylic_index = 1.0;
    let mut r_true = renderer(target.clone());
    let mut r_air = renderer(air);
    let a = r_true.render(&pose, &Fault::None, 1).unwrap();
    let b = r_air.render(&pose, &Fault::None, 1).unwrap();
    let g = target
        .grating(estimator::Axis::X, estimator::Pitch::Fine)
        .unwrap();
    let pa = strip_phase(&a.view().unwrap(), &cam, &target, g, &pose, 0.0).unwrap();
    let pb = strip_phase(&b.view().unwrap(), &cam, &target, g, &pose, 0.0).unwrap();
    println!("acrylic render {pa:.3} rad, air render {pb:.3} rad");
    assert!(wrap(pa).abs() < 0.12, "acrylic stack: {pa:.3}");
    assert!(
        wrap(pb - pa).abs() > 0.3,
        "air stack fits as well: {pa:.3} vs {pb:.3}"
    );
}

fn mean_rgb(f: &RgbFrame) -> [f64; 3] {
    let mut s = [0.0; 3];
    for px in f.data.chunks_exact(3) {
        for c in 0..3 {
            s[c] += px[c] as f64;
        }
    }
    s.map(|v| v / (f.width * f.height) as f64)
}

#[test]
fn faults_do_what_they_say() {
    let target = Target::default_thesis();
    let cam = Camera::default_eyecam();
    let mut r = renderer(target.clone());
    let pose = Pose::from_rpy(Vector3::new(0.1, 0.15, 0.55), 0.03, -0.02, 0.1);
    let good = r.render(&pose, &Fault::None, 3).unwrap();

    let black = r.render(&pose, &Fault::Black, 3).unwrap();
    assert!(
        mean_rgb(&black).iter().all(|&m| m < 3.0),
        "{:?}",
        mean_rgb(&black)
    );

    // A cast of gains (1.6, 1, 0.6) on linear light: the enclosure's mean colour
    // moves by those gains through gamma 2.2.
    let tint = r
        .render(
            &pose,
            &Fault::Tint {
                gain: [1.6, 1.0, 0.6],
            },
            3,
        )
        .unwrap();
    let (g, t) = (mean_rgb(&good), mean_rgb(&tint));
    let want_r = 1.6f64.powf(1.0 / 2.2);
    let want_b = 0.6f64.powf(1.0 / 2.2);
    assert!(
        (t[0] / g[0] - want_r).abs() < 0.1 && (t[2] / g[2] - want_b).abs() < 0.1,
        "{g:?} -> {t:?}"
    );

    // Snow: about `density` of the pixels replaced.
    let snow = r
        .render(
            &pose,
            &Fault::Snow {
                density: 0.1,
                sigma: 0.0,
            },
            3,
        )
        .unwrap();
    let changed = good
        .data
        .chunks_exact(3)
        .zip(snow.data.chunks_exact(3))
        .filter(|(a, b)| {
            a.iter()
                .zip(b.iter())
                .any(|(x, y)| (*x as i32 - *y as i32).abs() > 30)
        })
        .count() as f64
        / (good.width * good.height) as f64;
    assert!(
        (0.05..0.12).contains(&changed),
        "snow changed {changed:.3} of the pixels"
    );

    // Red blob: drawn where `draw_fault` puts it, on visible floor, away from the lights.
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let fault = r.draw_fault(FrameKind::RedBlob, &pose, &mut rng).unwrap();
    let Fault::RedBlob(RedBlob { centre, .. }) = fault else {
        panic!("{fault:?}")
    };
    let blob = r.render(&pose, &fault, 3).unwrap();
    let floor = Vector3::new(centre[0] as f64, centre[1] as f64, -target.body.height);
    let c = cam
        .project(&pose.target_to_camera(&floor))
        .expect("blob in front of the camera");
    assert!(cam.contains(&c, 5.0), "blob at {c}");
    let img = blob.view().unwrap();
    let [red, gr, bl] = img.rgb(c.x.round() as usize, c.y.round() as usize);
    assert!(
        red as i32 > gr as i32 + 80 && red as i32 > bl as i32 + 80,
        "blob centre {red} {gr} {bl}"
    );
    let before = good
        .view()
        .unwrap()
        .rgb(c.x.round() as usize, c.y.round() as usize);
    assert!(
        before[0] < 140,
        "the floor there was not red before: {before:?}"
    );
}

#[test]
fn same_seed_same_pixels_and_bad_inputs_are_errors() {
    let mut r = renderer(Target::default_thesis());
    let pose = poses()[1];
    let a = r.render(&pose, &Fault::None, 5).unwrap();
    let b = r.render(&pose, &Fault::None, 5).unwrap();
    let c = r.render(&pose, &Fault::None, 6).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    let mut short = vec![0u8; 100];
    assert!(r.render_into(&pose, &Fault::None, 1, &mut short).is_err());
    let under = Pose::from_rpy(Vector3::new(0.1, 0.1, -0.2), 0.0, 0.0, 0.0);
    assert!(r.render(&under, &Fault::None, 1).is_err());
    let nan = Pose::from_rpy(Vector3::new(f64::NAN, 0.1, 0.5), 0.0, 0.0, 0.0);
    assert!(r.render(&nan, &Fault::None, 1).is_err());
    // Looking at the horizon (roll 90 deg) renders (sky and floor), no panic.
    let sideways = Pose::from_rpy(Vector3::new(0.1, 0.1, 0.5), 1.57, 0.0, 0.0);
    assert!(r.render(&sideways, &Fault::None, 1).is_ok());
    let bad = RenderSettings {
        supersampling: 0,
        ..RenderSettings::default()
    };
    let err = Renderer::new(Camera::default_eyecam(), Target::default_thesis(), bad)
        .err()
        .unwrap();
    assert!(err.to_string().contains("supersampling"), "{err}");
}
