//! The monitor's text: the per-second table and the final summary.

use crate::rates::rate;
use crate::tally::IntervalSummary;
use std::fmt::Write as _;

/// A latency in the unit that keeps 3-4 significant digits ("812.3 us", "1.24 ms").
pub fn fmt_ns(ns: u64) -> String {
    match ns {
        0 => "-".to_string(),
        1..=999 => format!("{ns} ns"),
        1_000..=999_999 => format!("{:.1} us", ns as f64 / 1e3),
        1_000_000..=999_999_999 => format!("{:.2} ms", ns as f64 / 1e6),
        _ => format!("{:.2} s", ns as f64 / 1e9),
    }
}

/// The table of one interval (or of the run, `title` telling which).
pub fn render(title: &str, s: &IntervalSummary) -> String {
    let mut out = String::new();
    let c = &s.counts;
    let secs = s.seconds;
    let _ = writeln!(out, "{title}  t={:.1} s  (over {:.2} s)", s.at_s, secs);
    let _ = writeln!(
        out,
        "rates: frames {:.1}/s  poses {:.1}/s  valid {:.1}/s  references {:.1}/s  commands {:.1}/s",
        rate(c.frames, secs),
        rate(c.poses, secs),
        rate(c.valid_poses, secs),
        rate(c.references, secs),
        rate(c.commands, secs)
    );
    let _ = writeln!(
        out,
        "drops: estimator skipped {}  poses lost {}  frames missed by monitor {}  corrupt frames {}  over budget {}",
        c.estimator_dropped, c.poses_lost, c.frames_missed_here, c.frames_corrupt, c.over_budget
    );
    let _ = writeln!(
        out,
        "{:<18} {:>8} {:>10} {:>10} {:>10} {:>10}",
        "stage", "count", "p50", "p90", "p99", "max"
    );
    for (stage, m) in &s.stages {
        let _ = writeln!(
            out,
            "{:<18} {:>8} {:>10} {:>10} {:>10} {:>10}",
            stage.label(),
            m.count,
            fmt_ns(m.p50),
            fmt_ns(m.p90),
            fmt_ns(m.p99),
            fmt_ns(m.max)
        );
    }
    let a = &s.accuracy;
    if a.scored > 0 {
        let _ = writeln!(
            out,
            "accuracy vs reference ({} poses): position p50 {:.2} mm  p99 {:.2} mm  max {:.2} mm; \
             attitude p50 {:.3} deg  p99 {:.3} deg  max {:.3} deg",
            a.scored,
            a.position_p50_m * 1e3,
            a.position_p99_m * 1e3,
            a.position_max_m * 1e3,
            a.angle_p50_rad.to_degrees(),
            a.angle_p99_rad.to_degrees(),
            a.angle_max_rad.to_degrees()
        );
        let mean = a.axes.mean_m();
        let max = a.axes.max_abs_m;
        let _ = writeln!(
            out,
            "moire - reference per axis: mean x {:+.3} y {:+.3} z {:+.3} mm; max |x| {:.3} |y| {:.3} |z| {:.3} mm",
            mean[0] * 1e3,
            mean[1] * 1e3,
            mean[2] * 1e3,
            max[0] * 1e3,
            max[1] * 1e3,
            max[2] * 1e3
        );
    } else if c.references > 0 {
        let _ = writeln!(
            out,
            "accuracy: references arrive but no valid pose matched one"
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::Summary;
    use crate::rates::Counts;
    use crate::stage::Stage;
    use crate::tally::AccuracySummary;

    #[test]
    fn units_keep_their_digits() {
        assert_eq!(fmt_ns(0), "-");
        assert_eq!(fmt_ns(812), "812 ns");
        assert_eq!(fmt_ns(81_234), "81.2 us");
        assert_eq!(fmt_ns(1_236_000), "1.24 ms");
        assert_eq!(fmt_ns(12_360_000), "12.36 ms");
        assert_eq!(fmt_ns(12_000_000_000), "12.00 s");
    }

    #[test]
    fn the_table_shows_rates_drops_stages_and_accuracy() {
        let s = IntervalSummary {
            at_s: 3.0,
            seconds: 2.0,
            stages: vec![(
                Stage::CaptureToPose,
                Summary {
                    count: 40,
                    p50: 1_000_000,
                    p90: 2_000_000,
                    p99: 3_000_000,
                    max: 15_000_000,
                },
            )],
            counts: Counts {
                frames: 60,
                poses: 40,
                valid_poses: 30,
                estimator_dropped: 20,
                ..Default::default()
            },
            accuracy: AccuracySummary {
                scored: 30,
                position_p50_m: 0.0012,
                ..Default::default()
            },
        };
        let t = render("live", &s);
        assert!(
            t.contains("frames 30.0/s  poses 20.0/s  valid 15.0/s"),
            "{t}"
        );
        assert!(t.contains("estimator skipped 20"));
        let row = t.lines().find(|l| l.starts_with("capture->pose")).unwrap();
        assert!(row.contains("1.00 ms") && row.contains("15.00 ms"), "{row}");
        assert!(t.contains("position p50 1.20 mm"));
    }
}
