//! The end-of-run summary: accuracy against the reference poses and latency per stage,
//! formatted from what the collector accumulated (see [`crate::collector::tally`]).

use crate::collector::tally::{Dist, Tally};

fn line(name: &str, d: &Dist, unit: &str) -> String {
    match d.spread() {
        Some(s) => format!(
            "  {name:<25} n={:<5} p50={:>9.3} p99={:>9.3} max={:>9.3} {unit}",
            s.n, s.p50, s.p99, s.max
        ),
        None => format!("  {name:<25} (no data)"),
    }
}

/// The controller's part: the two latencies that end at a command, and the modes.
///
/// - capture -> command, the ground station's share: from the frame's arrival on the
///   frame service (`frame_publish_ns`) to the first command made from its pose;
///   the camera's own latency (exposure -> frame delivered) is left out, it is the
///   camera's and printed as its own stage;
/// - exposure -> command: from the frame's `capture_ns` (its exposure, what the
///   control law's latency compensation uses) to that command, camera included.
pub fn control(t: &Tally) -> String {
    let mut out = String::from("controller:\n");
    out += &line(
        "capture -> command",
        &t.capture_to_command,
        "ms  (ground station: frame on the frame service -> command)",
    );
    out += "\n";
    out += &line(
        "exposure -> command",
        &t.exposure_to_command,
        "ms  (camera + ground station: the pose's age the law compensates)",
    );
    out += "\n  modes: ";
    let mut steps: Vec<String> = Vec::new();
    if t.modes.earlier() > 0 {
        steps.push(format!("({} earlier changes)", t.modes.earlier()));
    }
    steps.extend(
        t.modes
            .changes()
            .map(|(since, m)| format!("{} at {:.1} s", m.name(), since as f64 * 1e-9)),
    );
    out += &steps.join(" -> ");
    out
}

/// The summary text.
pub fn render(t: &Tally) -> String {
    let mut out = String::new();
    out += &format!(
        "poses: {} ({} valid), frames dropped before the estimator: {}\n",
        t.poses, t.valid, t.frames_dropped
    );
    let mut refused: Vec<(String, u64)> = t
        .refused()
        .iter()
        .map(|&(code, n)| {
            let name = estimator::Reason::from_code(code)
                .map_or_else(|| format!("code {code}"), |r| r.name().to_string());
            (name, n)
        })
        .collect();
    if t.refused_other > 0 {
        refused.push(("other codes".into(), t.refused_other));
    }
    if !refused.is_empty() {
        // Stable: equal counts stay in the order first seen.
        refused.sort_by_key(|r| std::cmp::Reverse(r.1));
        let list: Vec<String> = refused.iter().map(|(n, k)| format!("{n} {k}")).collect();
        out += &format!("refused: {}\n", list.join(", "));
    }
    out += &format!(
        "accuracy vs reference ({} frames with a reference):\n",
        t.with_reference
    );
    out += &line("position error", &t.position_error, "mm");
    out += "\n";
    out += &line("attitude error", &t.attitude_error, "deg");
    out += "\n";
    out += &latency(t);
    out
}

/// The latency section: the camera's own latency, then the ground station's stages.
fn latency(t: &Tally) -> String {
    let l = &t.latency;
    let mut out = String::from("latency (monotonic clock):\n");
    out += &line(
        "camera: exposure -> sent",
        &l.camera,
        "ms  (the camera's own: render, or readout and transfer)",
    );
    out += "\n";
    let stages = [
        ("frame sent -> received", &l.sent_to_received),
        ("received -> estimate", &l.received_to_estimate),
        ("estimate", &l.estimate),
        ("estimate -> pose sent", &l.estimate_to_sent),
        ("frame sent -> pose sent", &l.frame_to_pose),
        ("exposure -> pose sent", &l.exposure_to_pose),
    ];
    for (name, d) in stages {
        out += &line(name, d, "ms");
        out += "\n";
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_config::{ControlCommand, ControlMode, PoseMsg, ReferencePose};

    fn tally_of(poses: &[PoseMsg]) -> Tally {
        let mut t = Tally::new();
        for p in poses {
            t.pose(p);
        }
        t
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
        let mut t = Tally::new();
        t.reference(&r);
        t.pose(&p);
        let text = render(&t);
        // 3 cm and 4 cm off: 50 mm.
        assert!(text.contains("p50=   50.000"), "{text}");
        assert!(text.contains("(1 frames with a reference)"), "{text}");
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

    /// The figure after `key` (`p50=`) in a summary row.
    fn figure(row: &str, key: &str) -> f64 {
        let at = row.find(key).unwrap_or_else(|| panic!("no {key} in {row}"));
        let rest = row[at + key.len()..].trim_start();
        let end = rest.find(' ').unwrap_or(rest.len());
        rest[..end]
            .parse()
            .unwrap_or_else(|_| panic!("{key} in {row}"))
    }

    /// Within the histograms' precision (3 significant digits).
    fn close(row: &str, key: &str, want: f64) {
        let got = figure(row, key);
        assert!(
            (got - want).abs() <= want * 1e-3 + 1e-3,
            "{key} {want} in {row}"
        );
    }

    #[test]
    fn the_camera_latency_is_its_own_stage_and_leaves_out_frames_without_pixels() {
        let ms = 1_000_000;
        // Two frames exposed 25 ms before they were sent; one corrupt frame stamped
        // when sent (no exposure): the camera's latency is 25 ms, not 0.
        let bad = estimator::Reason::BadFrame.code();
        let weak = estimator::Reason::WeakFringes.code();
        let poses = [
            stamped(0, 100 * ms, 125 * ms, 0),
            stamped(1, 150 * ms, 175 * ms, weak),
            stamped(2, 200 * ms, 200 * ms, bad),
            stamped(3, 250 * ms, 275 * ms, weak),
        ];
        let text = render(&tally_of(&poses));
        assert!(
            text.contains("poses: 4 (1 valid)")
                && text.contains("refused: weak-fringes 2, bad-frame 1"),
            "{text}"
        );
        let camera = row(&text, "camera: exposure -> sent");
        assert!(
            camera.contains("n=3 ") && camera.contains("p50=   25.000"),
            "{camera}"
        );
        let own = row(&text, "frame sent -> pose sent");
        assert!(
            own.contains("n=4 ") && own.contains("max=    1.200"),
            "{own}"
        );
        let total = row(&text, "exposure -> pose sent");
        assert!(
            total.contains("n=3 ") && total.contains("max=   26.200"),
            "{total}"
        );
    }

    fn command(
        pose_sequence: u64,
        pose_capture_ns: u64,
        t_ns: u64,
        mode: ControlMode,
    ) -> ControlCommand {
        ControlCommand {
            t_ns,
            pose_sequence,
            pose_capture_ns,
            mode: mode as u32,
            ..Default::default()
        }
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
        let mut t = tally_of(&poses);
        // Commands 2 ms and 3 ms after their frames were sent; one of a frame without
        // pixels (no exposure), one of an unknown pose: both left out; a second
        // command of the same pose is its age, not the loop's latency.
        let hover = ControlMode::Hover;
        for c in [
            command(4, 100 * ms, 127 * ms, hover),
            command(4, 100 * ms, 150 * ms, hover),
            command(5, 150 * ms, 178 * ms, hover),
            command(6, 200 * ms, 201 * ms, hover),
            command(9, 300 * ms, 300 * ms, hover),
        ] {
            t.command(&c);
        }
        let text = control(&t);
        let own = row(&text, "capture -> command");
        assert!(own.contains("n=2 "), "{own}");
        close(own, "p50=", 2.0);
        assert!(own.contains("max=    3.000"), "{own}");
        let all = row(&text, "exposure -> command");
        assert!(all.contains("n=2 "), "{all}");
        close(all, "p50=", 27.0);
        assert!(all.contains("max=   28.000"), "{all}");
        assert!(text.contains("modes: hover at 0.0 s"), "{text}");
    }

    #[test]
    fn a_flapping_mode_prints_its_last_changes_and_counts_the_earlier() {
        let mut t = Tally::new();
        let s = 1_000_000_000;
        for i in 0..1000u64 {
            let m = [ControlMode::Hold, ControlMode::Hover][(i % 2) as usize];
            t.command(&command(0, 0, 10 * s + i * s / 10, m));
        }
        let text = control(&t);
        let modes = row(&text, "modes:").trim_start();
        let n = crate::collector::tally::MAX_MODE_CHANGES;
        assert!(
            modes.starts_with(&format!("modes: ({} earlier changes) -> ", 1000 - n)),
            "{modes}"
        );
        // Times still count from the first change; the last is at 99.9 s.
        assert!(modes.ends_with("hover at 99.9 s"), "{modes}");
        assert_eq!(modes.matches(" at ").count(), n);
    }
}
