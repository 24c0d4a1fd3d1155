//! No input makes the estimator panic: random and degenerate frames, random sizes,
//! truncated buffers, random bytes as PNG, absurd camera and target files. Each gives a
//! clear error or an invalid estimate.

use estimator::records::decode_png;
use estimator::{
    find_lights, Camera, Estimator, EstimatorOptions, Method, Reason, RgbFrame, RgbImage, Target,
};
use proptest::prelude::*;

fn estimators() -> Vec<Estimator> {
    Method::ALL
        .iter()
        .map(|&m| {
            Estimator::new(
                Camera::default_eyecam(),
                Target::default_thesis(),
                m,
                EstimatorOptions::default(),
            )
        })
        .collect()
}

/// Runs the light stage and every method on a frame; all must return, none may panic.
fn run_all(image: &RgbImage, ests: &mut [Estimator]) {
    let _ = find_lights(image, &Camera::default_eyecam(), &Target::default_thesis());
    for (i, e) in ests.iter_mut().enumerate() {
        let r = e.estimate(image, i as u64, None);
        if image.width() != 640 || image.height() != 480 {
            assert_eq!(r.err(), Some(Reason::BadFrame));
        }
    }
}

fn filled(rgb: [u8; 3]) -> RgbFrame {
    let mut f = RgbFrame::new(640, 480);
    f.data
        .chunks_exact_mut(3)
        .for_each(|p| p.copy_from_slice(&rgb));
    f
}

#[test]
fn uniform_frames_give_reasons() {
    let mut ests = estimators();
    for rgb in [
        [0, 0, 0],
        [255, 255, 255],
        [255, 0, 0],
        [200, 30, 30],
        [0, 255, 0],
    ] {
        let f = filled(rgb);
        let image = f.view().unwrap();
        run_all(&image, &mut ests);
        for e in ests.iter_mut() {
            assert!(e.estimate(&image, 0, None).is_err(), "{rgb:?} gave a pose");
        }
    }
}

#[test]
fn truncated_buffers_are_refused_up_front() {
    let buf = vec![0u8; 640 * 480 * 3 - 1];
    assert!(RgbImage::new(640, 480, 640 * 3, &buf).is_err());
    assert!(RgbImage::new(0, 480, 0, &buf).is_err());
    assert!(RgbImage::new(640, 480, 100, &buf).is_err());
}

#[test]
fn truncated_and_corrupt_pngs_are_errors() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/samples/static/frames/000000.png");
    let Ok(bytes) = std::fs::read(&dir) else {
        eprintln!("skipping the sample-PNG part: ../shared/samples not found");
        return;
    };
    assert!(decode_png(&bytes, "whole").is_ok());
    for cut in [8, 33, 100, bytes.len() / 2, bytes.len() - 13] {
        assert!(decode_png(&bytes[..cut], "cut").is_err(), "cut at {cut}");
    }
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    for b in &mut flipped[mid..mid + 64] {
        *b ^= 0x5a;
    }
    assert!(decode_png(&flipped, "flipped").is_err());
}

#[test]
fn many_red_blobs_do_not_blow_up() {
    // 60 light-sized red discs scattered over the frame: the combination search is bounded.
    let mut f = filled([90, 92, 100]);
    let mut s = 12345u64;
    for _ in 0..60 {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
        let (cx, cy) = ((s >> 20) % 620 + 10, (s >> 40) % 460 + 10);
        for y in cy - 4..=cy + 4 {
            for x in cx - 4..=cx + 4 {
                if (x as f64 - cx as f64).hypot(y as f64 - cy as f64) <= 4.0 {
                    let i = 3 * (y as usize * 640 + x as usize);
                    f.data[i..i + 3].copy_from_slice(&[250, 60, 50]);
                }
            }
        }
    }
    let mut ests = estimators();
    run_all(&f.view().unwrap(), &mut ests);
}

fn absurd_number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e308".to_string()),
        Just("\"x\"".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn random_frames_of_random_sizes(w in 1usize..96, h in 1usize..96, seed in any::<u64>()) {
        let mut s = seed;
        let data: Vec<u8> = (0..w * h * 3)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (s >> 56) as u8
            })
            .collect();
        let image = RgbImage::new(w, h, 3 * w, &data).unwrap();
        let mut ests = estimators();
        run_all(&image, &mut ests);
    }

    #[test]
    fn random_full_frames(seed in any::<u64>(), redness in 0u8..=255) {
        let mut s = seed;
        let mut f = RgbFrame::new(640, 480);
        for p in f.data.chunks_exact_mut(3) {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let v = (s >> 40) as u32;
            p.copy_from_slice(&[redness.max((v & 0xff) as u8), (v >> 8) as u8, (v >> 16) as u8]);
        }
        let mut ests = estimators();
        run_all(&f.view().unwrap(), &mut ests);
    }

    #[test]
    fn random_bytes_are_not_a_png(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let _ = decode_png(&bytes, "random");
        let mut with_magic = vec![0x89, b'P', b'N', b'G', 13, 10, 26, 10];
        with_magic.extend_from_slice(&bytes);
        // Chunk CRCs make random bytes after the signature an error, never a frame.
        prop_assert!(decode_png(&with_magic, "random").is_err());
    }

    #[test]
    fn absurd_camera_files(text in ".{0,300}", field in 0usize..9, value in absurd_number()) {
        let _ = Camera::from_yaml_str(&text);
        let base = estimator::camera::DEFAULT_CAMERA_YAML;
        let numbers = ["640", "480", "525.0", "350.0", "240.0", "-0.28", "0.09", "0.0005", "-0.0004"];
        let mutated = base.replacen(numbers[field], &value, 1);
        if let Ok(camera) = Camera::from_yaml_str(&mutated) {
            // Whatever loads must be usable without panics.
            let f = RgbFrame::new(camera.width().min(800) as usize, camera.height().min(800) as usize);
            let mut e = Estimator::new(camera, Target::default_thesis(), Method::Moire, EstimatorOptions::default());
            let _ = e.estimate(&f.view().unwrap(), 0, None);
        }
    }

    #[test]
    fn absurd_target_files(text in ".{0,300}", field in 0usize..8, value in absurd_number()) {
        let _ = Target::from_toml_str(&text);
        let base = estimator::target::DEFAULT_TARGET_TOML;
        let numbers = ["0.004", "0.045", "0.2794", "0.0297", "0.003", "1.49", "0.001111", "1.0712"];
        let mutated = base.replacen(numbers[field], &value, 1);
        if let Ok(target) = Target::from_toml_str(&mutated) {
            let f = filled([90, 92, 100]);
            for m in Method::ALL {
                let mut e = Estimator::new(Camera::default_eyecam(), target.clone(), m, EstimatorOptions::default());
                let _ = e.estimate(&f.view().unwrap(), 0, None);
            }
        }
    }
}
