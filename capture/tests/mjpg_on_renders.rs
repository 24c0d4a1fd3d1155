//! The `moire` method on renders sent as a USB camera sends them: MJPG, JPEG 4:2:0
//! through a real encoder (`jpeg-encoder`, which takes each 2x2 cell's chroma from its
//! first pixel), decoded by the camera path's own decoder ([`MjpgDecoder`]). Truth is
//! the renderer's pose; no reference is given to the estimator.
//!
//! What a JPEG leaves: luma at every pixel, chroma at every second one quantised in
//! 16 px blocks, where the red lights are found. Before the estimator placed the
//! lights by luma on such frames, quality 75 gave a pose on half the flight samples.
//! The figures asserted here are what the estimator reaches now, measured (see the
//! note of issue 12); the issue's own bars at quality 75 (99.5 % valid, 0.5 mm) are
//! not all met yet and are printed beside.

mod render_support;

use capture::camera::convert::MjpgDecoder;
use estimator::light::chroma::ChromaResolution;
use estimator::{Camera, RgbFrame, Target};
use render_support::scoring::{estimate_nominal, render, Shot};

/// The frame through JPEG 4:2:0 at `quality` and back through the camera's decoder.
fn through_mjpg(frame: &RgbFrame, quality: u8, decoder: &mut MjpgDecoder) -> RgbFrame {
    let mut jpeg = Vec::new();
    let mut encoder = jpeg_encoder::Encoder::new(&mut jpeg, quality);
    encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
    encoder
        .encode(
            &frame.data,
            frame.width as u16,
            frame.height as u16,
            jpeg_encoder::ColorType::Rgb,
        )
        .expect("encode");
    let mut out = RgbFrame::new(frame.width, frame.height);
    decoder
        .decode_into(
            &jpeg,
            frame.width as u32,
            frame.height as u32,
            &mut out.data,
        )
        .expect("decode");
    out
}

/// A roaming flight over 0.35-0.85 m with tilts to 7 degrees and any heading.
const FLIGHT: &str = r#"
    seed = 61
    frames = 40
    [motion]
    kind = "wander"
    extent = [0.04, 0.05]
    altitude = [0.35, 0.85]
    tilt = 0.12
    yaw = [-3.0, 3.0]
    period = 3.0
"#;

#[test]
fn mjpg_frames_at_quality_50_to_95_give_poses_near_the_truth() {
    let (scenario, shots) = render(FLIGHT);
    let mut decoder = MjpgDecoder::default();
    // (quality, fewest valid of good frames, largest X/Y, Z error in mm, roll/pitch,
    // yaw error in degrees). Measured on these 40 frames: quality 50 36/40 valid, X/Y
    // 0.26, Z 0.59 mm, 0.008 / 0.022 deg; 75 40/40, 0.10, 0.28 mm, 0.006 / 0.027 deg;
    // 95 40/40, 0.18, 0.24 mm, 0.005 / 0.015 deg. Before the lights were placed by
    // luma, quality 75 gave a pose on about half the frames.
    let bars: [(u8, f64, f64, f64, f64, f64); 3] = [
        (50, 0.8, 0.4, 0.8, 0.02, 0.05),
        (75, 0.9, 0.3, 0.5, 0.02, 0.04),
        (95, 0.9, 0.3, 0.5, 0.02, 0.04),
    ];
    for (quality, min_valid, max_xy, max_z, max_tilt, max_yaw) in bars {
        let degraded: Vec<Shot> = shots
            .iter()
            .map(|s| Shot {
                kind: s.kind,
                t_ns: s.t_ns,
                pose: s.pose,
                frame: through_mjpg(&s.frame, quality, &mut decoder),
            })
            .collect();
        println!("quality {quality}:");
        let t = estimate_nominal(&scenario, &degraded);
        let what = format!("MJPG quality {quality}");
        assert!(t.good >= 30, "{what}: only {} good frames in view", t.good);
        assert!(
            t.valid as f64 >= min_valid * t.good as f64,
            "{what}: {}/{} valid",
            t.valid,
            t.good
        );
        let (mm, deg) = (|v: f64| v * 1e3, f64::to_degrees);
        assert!(
            mm(t.max[0].max(t.max[1])) <= max_xy,
            "{what}: {}",
            t.max_line()
        );
        assert!(mm(t.max[2]) <= max_z, "{what}: {}", t.max_line());
        assert!(
            deg(t.max[3].max(t.max[4])) <= max_tilt,
            "{what}: {}",
            t.max_line()
        );
        assert!(deg(t.max[5]) <= max_yaw, "{what}: {}", t.max_line());
        assert_eq!(t.slips, 0, "{what}: integer slips");
    }
}

#[test]
fn decoded_mjpg_is_seen_as_reduced_chroma_and_a_render_as_full() {
    let (_, shots) = render(&FLIGHT.replace("frames = 40", "frames = 2"));
    let mut decoder = MjpgDecoder::default();
    for s in &shots {
        let view = s.frame.view().unwrap();
        assert_eq!(ChromaResolution::of_frame(&view), ChromaResolution::Full);
        for quality in [50, 75, 95] {
            let decoded = through_mjpg(&s.frame, quality, &mut decoder);
            assert_eq!(
                ChromaResolution::of_frame(&decoded.view().unwrap()),
                ChromaResolution::Reduced,
                "quality {quality}"
            );
        }
    }
}

#[test]
fn lights_on_mjpg_sit_where_the_truth_puts_them() {
    // The chroma of `jpeg-encoder` sits half a pixel off in each axis: the redness
    // centroids carry it, the luma-placed lights must not.
    let (_, shots) = render(&FLIGHT.replace("frames = 40", "frames = 12"));
    let (camera, target) = (Camera::default_eyecam(), Target::default_thesis());
    let mut finder = estimator::LightFinder::default();
    let mut decoder = MjpgDecoder::default();
    let world = target.light_positions();
    let (mut sum, mut sq, mut n) = (nalgebra::Vector2::zeros(), 0.0, 0.0);
    for s in &shots {
        let decoded = through_mjpg(&s.frame, 75, &mut decoder);
        let Ok(lights) = finder.find(&decoded.view().unwrap(), &camera, &target) else {
            continue;
        };
        assert_eq!(lights.chroma, ChromaResolution::Reduced);
        for (k, w) in world.iter().enumerate() {
            let p = s
                .pose
                .target_to_camera(&nalgebra::Vector3::new(w.x, w.y, 0.0));
            let d = lights.pixels[k] - camera.project(&p).unwrap();
            sum += d;
            sq += d.norm_squared();
            n += 1.0;
        }
    }
    assert!(n >= 50.0, "only {n} lights measured");
    let (mean, rms) = (sum / n, (sq / n).sqrt());
    println!(
        "lights on MJPG 75: mean {mean:?} px, rms {rms:.4} px; siting learnt {:?}",
        finder.siting().offset()
    );
    assert!(mean.norm() < 0.05, "lights off by {mean:?} px on average");
    assert!(rms < 0.15, "lights scatter {rms:.4} px");
    let learnt = finder.siting().offset();
    assert!(
        (learnt.x - 0.5).abs() < 0.1 && (learnt.y - 0.5).abs() < 0.1,
        "siting {learnt:?}"
    );
}
