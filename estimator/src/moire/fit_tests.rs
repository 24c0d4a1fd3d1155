//! Tests of the joint fit (`super`).
use super::super::lens::LensSigma;
use super::*;
use crate::target::Target;

/// The fit problem with the lens held at `file`, whose rays the windows carry.
fn held<'a>(
    file: &'a Camera,
    strips: &'a [StripModel],
    lights: &'a [LightObs],
    windows: &'a [WindowPhase],
    measured: &'a [f64],
) -> Problem<'a> {
    Problem {
        base_camera: file,
        strips,
        lights,
        windows,
        measured,
        lens: None,
        table_rays: true,
        rolling: None,
    }
}

/// Lights and window phases exactly as a camera `true_offsets` away from the file
/// sees them from `pose`, expressed in the file camera's pixels.
fn observe(true_offsets: Vector4<f64>, pose: &Pose) -> (Vec<LightObs>, Vec<WindowPhase>) {
    let file = Camera::default_eyecam();
    let cam = with_offsets(&file, &true_offsets).unwrap();
    let target = Target::default_thesis();
    let lights = target
        .light_positions()
        .iter()
        .map(|p| {
            let t = Vector3::new(p.x, p.y, 0.0);
            LightObs {
                target: t,
                pixel: cam.project(&pose.target_to_camera(&t)).unwrap(),
                sigma: 0.05,
            }
        })
        .collect();
    let mut windows = Vec::new();
    for (i, s) in StripModel::of_target(&target).iter().enumerate() {
        for k in 0..8 {
            let along = s.start + (s.end - s.start) * (k as f64 + 0.5) / 8.0;
            let q = s.point(along, 0.5 * (s.band[0] + s.band[1]));
            let px = cam
                .project(&pose.target_to_camera(&Vector3::new(q.x, q.y, 0.0)))
                .unwrap();
            let n = cam.pixel_to_normalized(px);
            let phase = s
                .phase(&(pose.rotation * Vector3::new(n.x, n.y, 1.0)))
                .unwrap();
            windows.push(WindowPhase {
                strip: i,
                ray: file.pixel_to_normalized(px),
                pixel: px,
                predicted: phase,
                residual: 0.0,
                sigma: 0.02,
                amplitude: 500.0,
                count: 100,
                along,
                leak: 0.0,
                leak_vec: [0.0; crate::moire::demod::NC],
                noise: 0.02,
            });
        }
    }
    (lights, windows)
}

#[test]
fn a_lens_off_by_a_percent_is_recovered_and_its_evidence_points_at_it() {
    let truth = Pose::from_rpy(Vector3::new(0.1, 0.13, 0.42), 0.06, -0.04, 0.2);
    let offsets = Vector4::new(-0.0099, -3.5, 2.4, 0.0028);
    let (lights, windows) = observe(offsets, &truth);
    let file = Camera::default_eyecam();
    let strips = StripModel::of_target(&Target::default_thesis());
    let measured: Vec<f64> = windows.iter().map(|w| w.predicted).collect();
    let tolerance = LensSigma {
        focal: 0.02,
        centre_px: 8.0,
        k1: 0.01,
    };
    let mut problem = held(&file, &strips, &lights, &windows, &measured);
    let start = Pose::from_rpy(Vector3::new(0.101, 0.129, 0.424), 0.062, -0.041, 0.2);
    // Held to the file, the fit is millimetres off and its residuals show it.
    let held = problem.solve(&start, 30).unwrap();
    assert!((held.pose.position - truth.position).norm() > 1e-3);
    assert!(held.chi2 > 100.0, "{}", held.chi2);
    // The frame's lens evidence, one Gauss-Newton step from the file, points at
    // the true lens.
    let ev = problem.lens_evidence(&held.pose).unwrap();
    let step = -(ev.information + tolerance.information())
        .cholesky()
        .unwrap()
        .solve(&ev.gradient);
    let tol = [2e-4, 0.3, 0.3, 3e-4];
    for k in 0..4 {
        assert!((step[k] - offsets[k]).abs() < 3.0 * tol[k], "{k}: {step}");
    }
    // Freed under the tolerance, the fit finds the lens and the pose.
    problem.lens = Some(LensPrior {
        mean: Vector4::zeros(),
        information: tolerance.information(),
    });
    let free = problem.solve(&held.pose, 30).unwrap();
    let (found, _) = free.lens.unwrap();
    for k in 0..4 {
        assert!((found[k] - offsets[k]).abs() < tol[k], "{k}: {found}");
    }
    let dp = (free.pose.position - truth.position).norm();
    assert!(dp < 5e-5, "{dp}");
    // The principal point trades with the attitude: angles as good as it is found.
    assert!(
        free.pose.angle_to(&truth) < 5e-4,
        "{}",
        free.pose.angle_to(&truth)
    );
    assert!(free.chi2 < 1.0, "{}", free.chi2);
}
#[test]
fn correlated_leak_gives_the_exact_chi_square() {
    // Strip 2's eight windows all carry a common offset of 0.3 rad, as a term that
    // shifts the whole strip would leave, and a leak pattern that says exactly that
    // (0.3 rad, common to them). Everything else is exact.
    let pose = Pose::from_rpy(Vector3::new(0.1, 0.14, 0.5), 0.02, -0.01, 0.3);
    let (lights, mut windows) = observe(Vector4::zeros(), &pose);
    let mut measured: Vec<f64> = windows.iter().map(|w| w.predicted).collect();
    for (w, m) in windows.iter_mut().zip(&mut measured) {
        if w.strip == 2 {
            w.leak_vec[0] = 0.3;
            *m += 0.3;
        }
    }
    let file = Camera::default_eyecam();
    let strips = StripModel::of_target(&Target::default_thesis());
    let problem = held(&file, &strips, &lights, &windows, &measured);
    let state = State {
        position: pose.position,
        rotation: pose.rotation,
        lens: Vector4::zeros(),
        rate: Vector6::zeros(),
    };
    let chi2 = |p: &Problem| {
        let w = p.whitening().unwrap();
        p.evaluate(&state, 0, false, &w).unwrap().0.norm_squared()
    };
    // Under C = 0.02^2 I + 0.3^2 1 1^T the offset's chi-square is
    // n 0.3^2 / (0.02^2 + n 0.3^2) (Sherman-Morrison on the ones), n = 8.
    let expected = 8.0 * 0.09 / (0.0004 + 8.0 * 0.09);
    assert!(
        (chi2(&problem) - expected).abs() < 1e-6,
        "{}",
        chi2(&problem)
    );
    // Without the pattern the same offset costs 8 (0.3 / 0.02)^2 = 1800.
    let plain: Vec<WindowPhase> = windows
        .iter()
        .map(|w| WindowPhase {
            leak_vec: [0.0; NC],
            ..*w
        })
        .collect();
    let problem = Problem {
        windows: &plain,
        ..problem
    };
    assert!((chi2(&problem) - 1800.0).abs() < 1e-6);
}
