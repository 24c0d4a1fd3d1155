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
            "  {name:<24} n={:<5} p50={:>9.3} p99={:>9.3} max={:>9.3} {unit}",
            s.n, s.p50, s.p99, s.max
        ),
        None => format!("  {name:<24} (no data)"),
    }
}

/// Angle between two rotations given as (w, x, y, z), rad.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>().abs();
    2.0 * dot.min(1.0).acos()
}

/// The two stamps bounding a stage of a pose message.
type StagePair = fn(&PoseMsg) -> (u64, u64);

/// The controller's part: capture -> command latency, the ground station's own share
/// of it (frame sent -> command: the camera's exposure-to-delivery time, or the
/// synthetic camera's render time, left out), and the modes it went through.
pub fn control(
    poses: &[PoseMsg],
    capture_to_command_ms: &[f64],
    first_commands: &[(u64, u64)],
    modes: &[(u64, shm_config::ControlMode)],
) -> String {
    let mut out = String::from("controller:\n");
    out += &line(
        "capture -> command",
        spread(capture_to_command_ms.to_vec()),
        "ms",
    );
    let sent: HashMap<u64, u64> = poses
        .iter()
        .map(|p| (p.frame_sequence, p.frame_publish_ns))
        .collect();
    let own: Vec<f64> = first_commands
        .iter()
        .filter_map(|(seq, t)| {
            let sent = *sent.get(seq)?;
            (sent > 0 && *t >= sent).then(|| (t - sent) as f64 * 1e-6)
        })
        .collect();
    out += "\n";
    out += &line("frame sent -> command", spread(own), "ms");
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
    out += "\nlatency (monotonic clock):\n";
    let ms = |f: StagePair| {
        spread(
            poses
                .iter()
                .map(f)
                .filter(|(a, b)| *a > 0 && b >= a)
                .map(|(a, b)| (b - a) as f64 * 1e-6)
                .collect(),
        )
    };
    let stages: [(&str, StagePair); 6] = [
        ("capture -> frame sent", |p| {
            (p.capture_ns, p.frame_publish_ns)
        }),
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
        ("capture -> pose sent", |p| (p.capture_ns, p.publish_ns)),
    ];
    for (name, f) in stages {
        out += &line(name, ms(f), "ms");
        out += "\n";
    }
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
}
