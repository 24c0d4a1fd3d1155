//! The frame pipeline (`Estimator`): frame checks, the light gate, re-acquisition flags,
//! and the rule that no method returns a pose the light evidence contradicts.

mod lights_common;

use estimator::records::{list_frames, read_png, read_truth, FrameKind};
use estimator::{
    Camera, Estimator, EstimatorOptions, IntegerSource, Method, Pose, Reason, RgbFrame, RgbImage,
    Target,
};
use lights_common::*;
use nalgebra::Vector3;
use std::path::Path;

fn estimator(method: Method) -> Estimator {
    Estimator::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        method,
        EstimatorOptions::default(),
    )
}

fn level_pose() -> Pose {
    Pose::from_rpy(Vector3::new(0.1075, 0.1397, 0.6), 0.02, -0.01, 0.3)
}

#[test]
fn frames_of_the_wrong_size_are_bad_frames() {
    for method in Method::ALL {
        let mut est = estimator(method);
        let small = RgbFrame::new(320, 240);
        assert_eq!(
            est.estimate(&small.view().unwrap(), 0, None).err(),
            Some(Reason::BadFrame)
        );
        // A padded stride of the right size is fine to look at (and black).
        let buf = vec![0u8; 480 * 2000];
        let padded = RgbImage::new(640, 480, 2000, &buf).unwrap();
        assert_eq!(
            est.estimate(&padded, 0, None).err(),
            Some(Reason::NoPicture)
        );
    }
}

#[test]
fn lights_method_flags_reacquisition_after_a_black_frame() {
    let camera = Camera::default_eyecam();
    let target = Target::default_thesis();
    let pose = level_pose();
    let good = render(&camera, &pose, &lights(&target));
    let black = RgbFrame::new(640, 480);
    let mut est = estimator(Method::Lights);
    let first = est.estimate(&good.view().unwrap(), 0, None).unwrap();
    assert!(first.reacquired);
    assert_eq!(first.integers, IntegerSource::NotUsed);
    assert!((first.pose.position - pose.position).norm() < 0.005);
    let u = first
        .uncertainty
        .expect("the lights fit gives an uncertainty");
    assert!(u.position.iter().all(|s| *s > 0.0 && *s < 0.01), "{u:?}");
    let second = est
        .estimate(&good.view().unwrap(), 50_000_000, None)
        .unwrap();
    assert!(!second.reacquired);
    assert_eq!(
        est.estimate(&black.view().unwrap(), 100_000_000, None)
            .err(),
        Some(Reason::NoPicture)
    );
    let again = est
        .estimate(&good.view().unwrap(), 150_000_000, None)
        .unwrap();
    assert!(again.reacquired);
}

/// Every method on the shared samples: each pose given is near the truth (a refusal is
/// allowed, a wrong pose is not); the lights method gives every good frame a pose.
#[test]
fn no_method_gives_a_wrong_pose_on_the_samples() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/samples");
    if !root.is_dir() {
        eprintln!("skipping: ../shared/samples not found");
        return;
    }
    for set in ["static", "flight"] {
        let dir = root.join(set);
        let truth = read_truth(&dir.join("truth.csv")).unwrap();
        let frames = list_frames(&dir).unwrap();
        let images: Vec<RgbFrame> = frames.iter().map(|(_, p)| read_png(p).unwrap()).collect();
        for method in Method::ALL {
            let mut est = estimator(method);
            let mut valid = 0;
            for (t, img) in truth.iter().zip(&images) {
                let r = est.estimate(&img.view().unwrap(), t.t_ns, Some(&t.pose));
                if let Ok(fix) = r {
                    let dp = (fix.pose.position - t.pose.position).norm();
                    let da = fix.pose.angle_to(&t.pose).to_degrees();
                    assert!(
                        dp < 0.05 && da < 5.0,
                        "{method} {set} frame {}: pose {dp:.3} m / {da:.2} deg off",
                        t.frame
                    );
                    valid += 1;
                } else if t.kind == FrameKind::Good && method == Method::Lights {
                    panic!("lights {set} frame {}: {:?}", t.frame, r.err());
                }
            }
            eprintln!("{method} {set}: {valid} of {} frames valid", truth.len());
        }
    }
}
