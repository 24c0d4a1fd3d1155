//! Rendering a scenario with its truth and scoring the `moire` method's poses against
//! it: shared by the accuracy tests on renders (clean, degraded as a camera delivers).

use capture::render::FrameKind;
use capture::scenario::motion::target_in_view;
use capture::scenario::Scenario;
use capture::synth::SynthSource;
use estimator::score;
use estimator::{Axis, Camera, Estimator, EstimatorOptions, Method, Pose, RgbFrame, Target};
use std::path::Path;

/// One rendered frame with its truth.
pub struct Shot {
    pub kind: FrameKind,
    pub t_ns: u64,
    pub pose: Pose,
    pub frame: RgbFrame,
}

/// Renders every frame of a scenario given as TOML (paths relative to the shipped
/// scenarios, so `target = "targets/misaligned.toml"` finds the shipped target file).
pub fn render(toml: &str) -> (Scenario, Vec<Shot>) {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let scenario = Scenario::from_toml_str(toml, &base).expect("scenario");
    let mut source = SynthSource::new(scenario.clone()).expect("renderer");
    let (w, h) = (source.width() as usize, source.height() as usize);
    let shots = (0..scenario.frames)
        .map(|_| {
            let mut frame = RgbFrame::new(w, h);
            let info = source.next_frame(&mut frame.data).expect("frame");
            Shot {
                kind: info.kind,
                t_ns: info.t_ns,
                pose: info.pose,
                frame,
            }
        })
        .collect();
    (scenario, shots)
}

/// Largest errors, counts and failures of one run.
#[derive(Debug, Default)]
pub struct Tally {
    /// Good frames with the whole target in view, and how many gave a pose.
    pub good: usize,
    pub valid: usize,
    /// X, Y, Z (m), roll, pitch, yaw (rad).
    pub max: [f64; 6],
    /// Poses beyond the bars on faulted frames.
    pub wrong_on_faults: usize,
    pub slips: usize,
    pub reacquisitions: usize,
    /// Why good frames in view gave no pose.
    pub refusals: Vec<(usize, String)>,
}

impl Tally {
    /// Scores one pose against the truth: its absolute errors, kept in the maxima.
    pub fn record(&mut self, est: &Pose, truth: &Pose) -> [f64; 6] {
        let e = errors(est, truth);
        for (m, v) in self.max.iter_mut().zip(e) {
            *m = m.max(v);
        }
        e
    }

    /// The largest errors, mm and degrees.
    pub fn max_line(&self) -> String {
        max_line(&self.max)
    }
}

/// Largest errors X, Y, Z (m), roll, pitch, yaw (rad) as mm and degrees.
pub fn max_line(m: &[f64; 6]) -> String {
    format!(
        "max x {:.3} y {:.3} z {:.3} mm | roll {:.4} pitch {:.4} yaw {:.4} deg",
        m[0] * 1e3,
        m[1] * 1e3,
        m[2] * 1e3,
        m[3].to_degrees(),
        m[4].to_degrees(),
        m[5].to_degrees()
    )
}

/// Absolute errors X, Y, Z (m), roll, pitch, yaw (rad) of `est` against `truth`.
pub fn errors(est: &Pose, truth: &Pose) -> [f64; 6] {
    score::errors(est, truth).map(f64::abs)
}

/// Runs the moire method over the shots (no reference) and scores against the truth.
pub fn estimate(scenario: &Scenario, shots: &[Shot], camera: Camera, target: Target) -> Tally {
    let mut est = Estimator::new(camera, target, Method::Moire, EstimatorOptions::default());
    let mut t = Tally::default();
    for (i, s) in shots.iter().enumerate() {
        let result = est.estimate(&s.frame.view().unwrap(), s.t_ns, None);
        if let Ok(fix) = &result {
            t.reacquisitions += fix.reacquired as usize;
        }
        let in_view = target_in_view(&scenario.camera, &scenario.target, &s.pose, 2.0);
        match (s.kind, result) {
            (FrameKind::Good, Ok(fix)) => {
                let e = t.record(&fix.pose, &s.pose);
                // Half a fine moire period on the target (h k L / d) is a slip.
                let h = s.pose.position.z;
                let slipped = [(Axis::X, e[0]), (Axis::Y, e[1])]
                    .iter()
                    .any(|&(axis, err)| {
                        score::fine_period(&scenario.target, axis, h).is_some_and(|p| err > 0.5 * p)
                    });
                t.slips += slipped as usize;
                t.good += in_view as usize;
                t.valid += in_view as usize;
            }
            (FrameKind::Good, Err(reason)) => {
                if in_view {
                    t.good += 1;
                    t.refusals.push((i, reason.to_string()));
                }
            }
            (_, Ok(fix)) => {
                let e = errors(&fix.pose, &s.pose);
                let beyond = e[..3].iter().any(|v| *v > 0.5e-3)
                    || e[3] > 0.03f64.to_radians()
                    || e[4] > 0.03f64.to_radians()
                    || e[5] > 0.05f64.to_radians();
                t.wrong_on_faults += beyond as usize;
            }
            (_, Err(_)) => {}
        }
    }
    println!(
        "valid {}/{} | {} | slips {} | wrong on faults {} | re-acquisitions {}",
        t.valid,
        t.good,
        t.max_line(),
        t.slips,
        t.wrong_on_faults,
        t.reacquisitions
    );
    for (i, r) in &t.refusals {
        println!("  frame {i} at {:.3} m: {r}", shots[*i].pose.position.z);
    }
    t
}

/// [`estimate`] with the shipped camera and target, as the frames were rendered.
pub fn estimate_nominal(scenario: &Scenario, shots: &[Shot]) -> Tally {
    let (camera, target) = (Camera::default_eyecam(), Target::default_thesis());
    estimate(scenario, shots, camera, target)
}

pub fn assert_bars(t: &Tally, what: &str, angle_deg: [f64; 3], min_valid: f64) {
    for (k, axis) in ["X", "Y", "Z"].iter().enumerate() {
        assert!(
            t.max[k] <= 0.5e-3,
            "{what}: {axis} error {:.3} mm",
            t.max[k] * 1e3
        );
    }
    for (k, axis) in ["roll", "pitch", "yaw"].iter().enumerate() {
        let e = t.max[3 + k].to_degrees();
        assert!(e <= angle_deg[k], "{what}: {axis} error {e:.4} deg");
    }
    assert_eq!(t.slips, 0, "{what}: integer slips");
    assert_eq!(
        t.wrong_on_faults, 0,
        "{what}: wrong poses on faulted frames"
    );
    assert!(t.good > 0, "{what}: no good frame in view");
    assert!(
        t.valid as f64 >= min_valid * t.good as f64,
        "{what}: only {}/{} good frames valid",
        t.valid,
        t.good
    );
}
