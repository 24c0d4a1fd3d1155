//! The `moire` method on a fast approach through a rolling shutter (30 ms readout,
//! 4 ms exposure, up to 0.38 m/s and 30 deg/s), rendered here with each row at its
//! own time (CONVENTIONS.md, "Time of a frame"); truth is the middle row's pose.
//!
//! Through a global-shutter model no pose came out of such frames (the lights are no
//! rigid view, every window sees its own attitude). With the readout configured:
//! - given the motion over each frame (what a gyro and the track give; here from the
//!   truth's central differences), the poses meet the bars;
//! - with only its own track to go by, the estimator gives few poses on this weave
//!   (its yaw rate changes by 14 deg/s between frames, beyond what a 20 Hz track of
//!   poses follows), and none beyond the bars: a middle-row pose extrapolated with a
//!   rate known that badly is refused, not given.

mod render_support;

use estimator::motion::{FrameMotion, Rate, RowMotion};
use estimator::{score, Camera, Estimator, EstimatorOptions, Method, Target};
use render_support::scoring::{max_line, render, Shot};

/// The rolling-shutter approach of `scenarios/rolling.toml`, its first 40 frames
/// (0.80 down to about 0.65 m, the weave at full speed).
fn approach() -> Vec<Shot> {
    let toml = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/rolling.toml"),
    )
    .expect("rolling.toml")
    .replace("frames = 140", "frames = 40");
    render(&toml).1
}

const READOUT_S: f64 = 0.030;

fn estimator() -> Estimator {
    let options = EstimatorOptions {
        readout_s: READOUT_S,
        ..EstimatorOptions::default()
    };
    Estimator::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        Method::Moire,
        options,
    )
}

/// Largest |error| per axis (m, rad) over the poses given, and how many.
fn errors(poses: &[(usize, estimator::Pose)], shots: &[Shot]) -> [f64; 6] {
    let mut max = [0.0f64; 6];
    for (i, p) in poses {
        for (m, e) in max.iter_mut().zip(score::errors(p, &shots[*i].pose)) {
            *m = m.max(e.abs());
        }
    }
    max
}

fn within_bars(m: &[f64; 6]) -> bool {
    m[..3].iter().all(|e| *e <= 0.5e-3) && m[3..].iter().all(|e| *e <= 0.05f64.to_radians())
}

#[test]
fn with_the_motion_given_rolling_frames_meet_the_bars() {
    let shots = approach();
    let mut est = estimator();
    let (mut given, mut refused) = (Vec::new(), Vec::new());
    for i in 1..shots.len() - 1 {
        let (a, s, b) = (&shots[i - 1], &shots[i], &shots[i + 1]);
        let dt = (b.t_ns - a.t_ns) as f64 * 1e-9;
        let rate = Rate {
            velocity: (b.pose.position - a.pose.position) / dt,
            omega: (a.pose.rotation.inverse() * b.pose.rotation).scaled_axis() / dt,
        };
        let motion = FrameMotion::Known(RowMotion {
            pose: s.pose,
            rate,
            readout_s: READOUT_S,
            rows: s.frame.height,
            sigma_velocity: 0.03,
            sigma_omega: 0.05,
        });
        match est.estimate_moving(&s.frame.view().unwrap(), s.t_ns, None, &motion) {
            Ok(fix) => given.push((i, fix.pose)),
            Err(r) => refused.push((i, r)),
        }
    }
    let max = errors(&given, &shots);
    println!(
        "{} of {} given, {}; refused {refused:?}",
        given.len(),
        shots.len() - 2,
        max_line(&max)
    );
    assert!(within_bars(&max), "{}", max_line(&max));
    assert!(given.len() + 1 >= shots.len() - 2, "refused {refused:?}");
}

#[test]
fn from_its_own_track_it_gives_no_pose_beyond_the_bars() {
    let shots = approach();
    let mut est = estimator();
    let mut given = Vec::new();
    for (i, s) in shots.iter().enumerate() {
        if let Ok(fix) = est.estimate(&s.frame.view().unwrap(), s.t_ns, None) {
            given.push((i, fix.pose));
        }
    }
    let max = errors(&given, &shots);
    println!(
        "{} of {} given, {}",
        given.len(),
        shots.len(),
        max_line(&max)
    );
    assert!(within_bars(&max), "{}", max_line(&max));
}

#[test]
fn the_same_frames_through_a_global_shutter_model_give_nothing_right() {
    // The baseline the issue measured: without the readout the lights fail the
    // layout or the fringes the checks, and nothing wrong is given either.
    let shots = approach();
    let mut est = Estimator::new(
        Camera::default_eyecam(),
        Target::default_thesis(),
        Method::Moire,
        EstimatorOptions::default(),
    );
    let mut given = Vec::new();
    for (i, s) in shots.iter().enumerate() {
        if let Ok(fix) = est.estimate(&s.frame.view().unwrap(), s.t_ns, None) {
            given.push((i, fix.pose));
        }
    }
    println!("global model: {} of {} given", given.len(), shots.len());
    assert!(given.len() <= shots.len() / 4, "{} given", given.len());
    assert!(within_bars(&errors(&given, &shots)));
}
