//! The end-of-run summary: accuracy against the reference poses and latency per stage.

use std::collections::HashMap;

use shm_config::{PoseMsg, ReferencePose};

/// Percentiles of a sample set (nearest rank).
pub struct Spread {
    pub n: usize,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

pub fn spread(mut v: Vec<f64>) -> Option<Spread> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    Some(Spread {
        n: v.len(),
        p50: at(0.5),
        p99: at(0.99),
        max: v[v.len() - 1],
    })
}

fn line(name: &str, s: Option<Spread>, unit: &str) -> String {
    match s {
        Some(s) => format!(
            "  {name:<25} n={:<5} p50={:>9.3} p99={:>9.3} max={:>9.3} {unit}",
            s.n, s.p50, s.p99, s.max
        ),
        None => format!("  {name:<25} (no data)"),
    }
}

/// Angle between two rotations given as (w, x, y, z), rad.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>().abs();
    2.0 * dot.min(1.0).acos()
}

/// The two stamps bounding a stage of a pose message.
type StagePair = fn(&PoseMsg) -> (u64, u64);

/// The controller's part: the two latencies that end at a command, and the modes.
///
/// - capture -> command, the ground station's share: from the frame's arrival on the
///   frame service (`frame_publish_ns`) to the first command made from its pose;
///   the camera's own latency (exposure -> frame delivered) is left out, it is the
///   camera's and printed as its own stage;
/// - exposure -> command: from the frame's `capture_ns` (its exposure, what the
///   control law's latency compensation uses) to that command, camera included.
pub fn control(
    poses: &[PoseMsg],
    first_commands: &[(u64, u64)],
    modes: &[(u64, shm_config::ControlMode)],
) -> String {
    // Both from the join of each first command with its pose, so that frames without
    // an exposure (see `exposed`) are left out of both alike.
    let by_sequence: HashMap<u64, &PoseMsg> = poses.iter().map(|p| (p.frame_sequence, p)).collect();
    let since = |stamp: fn(&PoseMsg) -> u64| -> Vec<f64> {
        first_commands
            .iter()
            .filter_map(|(seq, t)| {
                let p = by_sequence.get(seq).filter(|p| exposed(p))?;
                let from = stamp(p);
                (from > 0 && *t >= from).then(|| (t - from) as f64 * 1e-6)
            })
            .collect()
    };
    let mut out = String::from("controller:\n");
    out += &line(
        "capture -> command",
        spread(since(|p| p.frame_publish_ns)),
        "ms  (ground station: frame on the frame service -> command)",
    );
    out += "\n";
    out += &line(
        "exposure -> command",
        spread(since(|p| p.capture_ns)),
        "ms  (camera + ground station: the pose's age the law compensates)",
    );
    out += "\n  modes: ";
    let t0 = modes.first().map_or(0, |m| m.0);
    let steps: Vec<String> = modes
        .iter()
        .map(|(t, m)| {
            format!(
                "{} at {:.1} s",
                m.name(),
                t.saturating_sub(t0) as f64 * 1e-9
            )
        })
        .collect();
    out += &steps.join(" -> ");
    out
}

/// A frame with pixels: one without (corrupt, or no pose to render) was stamped when
/// sent, had no exposure, and says nothing about the camera.
fn exposed(p: &PoseMsg) -> bool {
    p.is_valid() || p.reason != estimator::Reason::BadFrame.code()
}

/// The summary text.
pub fn render(poses: &[PoseMsg], refs: &HashMap<u64, ReferencePose>) -> String {
    let mut out = String::new();
    let valid = poses.iter().filter(|p| p.is_valid()).count();
    let dropped: u64 = poses.iter().map(|p| p.frames_dropped as u64).sum();
    out += &format!(
        "poses: {} ({} valid), frames dropped before the estimator: {}\n",
        poses.len(),
        valid,
        dropped
    );
    let mut refused: Vec<(String, usize)> = Vec::new();
    for p in poses.iter().filter(|p| !p.is_valid()) {
        let name = estimator::Reason::from_code(p.reason)
            .map_or_else(|| format!("code {}", p.reason), |r| r.name().to_string());
        match refused.iter_mut().find(|(n, _)| *n == name) {
            Some((_, k)) => *k += 1,
            None => refused.push((name, 1)),
        }
    }
    if !refused.is_empty() {
        refused.sort_by_key(|r| std::cmp::Reverse(r.1));
        let list: Vec<String> = refused.iter().map(|(n, k)| format!("{n} {k}")).collect();
        out += &format!("refused: {}\n", list.join(", "));
    }
    let mut pos_mm = Vec::new();
    let mut att_deg = Vec::new();
    let mut with_ref = 0;
    for p in poses {
        let Some(r) = refs.get(&p.capture_ns) else {
            continue;
        };
        with_ref += 1;
        if !p.is_valid() {
            continue;
        }
        let d: f64 = (0..3)
            .map(|i| (p.position[i] - r.position[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        pos_mm.push(d * 1000.0);
        att_deg.push(angle_between(p.quaternion_wxyz, r.quaternion_wxyz).to_degrees());
    }
    out += &format!("accuracy vs reference ({with_ref} frames with a reference):\n");
    out += &line("position error", spread(pos_mm), "mm");
    out += "\n";
    out += &line("attitude error", spread(att_deg), "deg");
    out += "\n";
    out += &latency(poses);
    out
}

/// The latency section: the camera's own latency, then the ground station's stages.
fn latency(poses: &[PoseMsg]) -> String {
    let ms = |f: StagePair, of: &dyn Fn(&PoseMsg) -> bool| {
        spread(
            poses
                .iter()
                .filter(|p| of(p))
                .map(f)
                .filter(|(a, b)| *a > 0 && b >= a)
                .map(|(a, b)| (b - a) as f64 * 1e-6)
                .collect(),
        )
    };
    let mut out = String::from("latency (monotonic clock):\n");
    out += &line(
        "camera: exposure -> sent",
        ms(|p| (p.capture_ns, p.frame_publish_ns), &exposed),
        "ms  (the camera's own: render, or readout and transfer)",
    );
    out += "\n";
    let stages: [(&str, StagePair); 5] = [
        ("frame sent -> received", |p| {
            (p.frame_publish_ns, p.receive_ns)
        }),
        ("received -> estimate", |p| {
            (p.receive_ns, p.estimate_start_ns)
        }),
        ("estimate", |p| (p.estimate_start_ns, p.estimate_end_ns)),
        ("estimate -> pose sent", |p| {
            (p.estimate_end_ns, p.publish_ns)
        }),
        ("frame sent -> pose sent", |p| {
            (p.frame_publish_ns, p.publish_ns)
        }),
    ];
    for (name, f) in stages {
        out += &line(name, ms(f, &|_| true), "ms");
        out += "\n";
    }
    out += &line(
        "exposure -> pose sent",
        ms(|p| (p.capture_ns, p.publish_ns), &exposed),
        "ms",
    );
    out += "\n";
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_by_nearest_rank() {
        let s = spread((1..=100).map(f64::from).collect()).unwrap();
        assert_eq!((s.p50, s.p99, s.max), (50.0, 99.0, 100.0));
        assert!(spread(vec![]).is_none());
    }

    #[test]
    fn accuracy_pairs_by_capture_time() {
        let r = ReferencePose {
            t_ns: 10,
            position: [0.0, 0.0, 1.0],
            quaternion_wxyz: [0.0, 1.0, 0.0, 0.0],
            ..Default::default()
        };
        let p = PoseMsg {
            capture_ns: 10,
            valid: 1,
            position: [0.03, 0.04, 1.0],
            quaternion_wxyz: [0.0, 1.0, 0.0, 0.0],
            ..Default::default()
        };
        let text = render(&[p], &HashMap::from([(10, r)]));
        // 3 cm and 4 cm off: 50 mm.
        assert!(text.contains("p50=   50.000"), "{text}");
    }

    fn stamped(seq: u64, capture: u64, sent: u64, reason: u16) -> PoseMsg {
        PoseMsg {
            frame_sequence: seq,
            capture_ns: capture,
            frame_publish_ns: sent,
            receive_ns: sent + 100_000,
            estimate_start_ns: sent + 100_000,
            estimate_end_ns: sent + 1_100_000,
            publish_ns: sent + 1_200_000,
            valid: u8::from(reason == 0),
            reason,
            ..Default::default()
        }
    }

    fn row<'a>(text: &'a str, name: &str) -> &'a str {
        text.lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap_or_else(|| panic!("no `{name}` in\n{text}"))
    }

    #[test]
    fn the_camera_latency_is_its_own_stage_and_leaves_out_frames_without_pixels() {
        let ms = 1_000_000;
        // Two frames exposed 25 ms before they were sent; one corrupt frame stamped
        // when sent (no exposure): the camera's latency is 25 ms, not 0.
        let bad = estimator::Reason::BadFrame.code();
        let poses = [
            stamped(0, 100 * ms, 125 * ms, 0),
            stamped(1, 150 * ms, 175 * ms, estimator::Reason::WeakFringes.code()),
            stamped(2, 200 * ms, 200 * ms, bad),
        ];
        let text = render(&poses, &HashMap::new());
        let camera = row(&text, "camera: exposure -> sent");
        assert!(
            camera.contains("n=2 ") && camera.contains("p50=   25.000"),
            "{camera}"
        );
        let own = row(&text, "frame sent -> pose sent");
        assert!(
            own.contains("n=3 ") && own.contains("max=    1.200"),
            "{own}"
        );
        let total = row(&text, "exposure -> pose sent");
        assert!(
            total.contains("n=2 ") && total.contains("max=   26.200"),
            "{total}"
        );
    }

    #[test]
    fn capture_to_command_starts_at_the_frame_sent_exposure_to_command_at_the_exposure() {
        let ms = 1_000_000;
        let bad = estimator::Reason::BadFrame.code();
        let poses = [
            stamped(4, 100 * ms, 125 * ms, 0),
            stamped(5, 150 * ms, 175 * ms, 0),
            stamped(6, 200 * ms, 200 * ms, bad),
        ];
        // Commands 2 ms and 3 ms after their frames were sent; one of a frame without
        // pixels (no exposure), one of an unknown pose: both left out.
        let firsts = [(4, 127 * ms), (5, 178 * ms), (6, 201 * ms), (9, 300 * ms)];
        let modes = [(0, shm_config::ControlMode::Hover)];
        let text = control(&poses, &firsts, &modes);
        let own = row(&text, "capture -> command");
        assert!(
            own.contains("n=2 ") && own.contains("p50=    2.000"),
            "{own}"
        );
        assert!(own.contains("max=    3.000"), "{own}");
        let all = row(&text, "exposure -> command");
        assert!(
            all.contains("n=2 ") && all.contains("p50=   27.000"),
            "{all}"
        );
        assert!(all.contains("max=   28.000"), "{all}");
        assert!(text.contains("modes: hover at 0.0 s"));
    }
}
