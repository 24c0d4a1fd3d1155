//! `perf report`: an interval log turned into percentile plots, `.hgrm` tables and a
//! summary.
//!
//! The intervals of each tag are added up into the distribution of the whole run. Latency
//! stages share one plot (they are comparable, in one time unit); pose-error tags, when
//! the run had references, get their own plots in mm and degrees. Each tag also gets
//! the classic HdrHistogram percentile table (`<tag>.hgrm`), which HdrHistogram's own
//! plotters read.

use crate::accuracy::{ANGLE_TAG, POSITION_TAG};
use crate::interval_log::{parse, LogContents, LogError};
use crate::plot::{percentile_plot, PlotError, PlotSpec, Series};
use crate::stage::Stage;
use hdrhistogram::Histogram;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("reading {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Log { path: PathBuf, source: LogError },
    #[error("{path} holds no interval histogram (was the monitor run with --log and did any pose arrive?)")]
    NoIntervals { path: PathBuf },
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// What a report made.
#[derive(Debug, Default)]
pub struct Report {
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// The summary table (also in `summary.txt`).
    pub summary: String,
    /// The log's last line was cut (the monitor was killed) and skipped.
    pub truncated_tail: bool,
}

/// Time unit to draw `max_ns` in: (ns per unit, unit name).
pub fn time_unit(max_ns: u64) -> (f64, &'static str) {
    if max_ns < 2_000_000 {
        (1e3, "us")
    } else if max_ns < 2_000_000_000 {
        (1e6, "ms")
    } else {
        (1e9, "s")
    }
}

/// The classic HdrHistogram percentile table, values divided by `value_per_unit`.
pub fn hgrm_text(h: &Histogram<u64>, value_per_unit: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    let mut total = 0u64;
    for v in h.iter_quantiles(5) {
        let p = v.quantile_iterated_to();
        let value = v.value_iterated_to() as f64 / value_per_unit;
        total += v.count_since_last_iteration();
        if p < 1.0 {
            let _ = writeln!(
                out,
                "{value:>12.3} {p:>14.12} {total:>10} {:>14.2}",
                1.0 / (1.0 - p)
            );
        } else {
            let _ = writeln!(out, "{value:>12.3} {p:>14.12} {total:>10}");
        }
    }
    let _ = writeln!(
        out,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() / value_per_unit,
        h.stdev() / value_per_unit
    );
    let _ = writeln!(
        out,
        "#[Max     = {:>12.3}, Total count    = {:>12}]",
        h.max() as f64 / value_per_unit,
        h.len()
    );
    let _ = writeln!(
        out,
        "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
        h.buckets(),
        h.distinct_values()
    );
    out
}

/// One summary row: count, p50, p90, p99, p99.9, max in `value_per_unit`.
fn summary_row(name: &str, h: &Histogram<u64>, value_per_unit: f64, unit: &str) -> String {
    let q = |p: f64| h.value_at_quantile(p) as f64 / value_per_unit;
    format!(
        "{name:<22} {:>9} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {unit}\n",
        h.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        q(0.999),
        h.max() as f64 / value_per_unit
    )
}

/// Reads the interval log at `log` and writes the report into `out_dir` (created).
pub fn run(log: &Path, out_dir: &Path) -> Result<Report, ReportError> {
    let bytes = std::fs::read(log).map_err(|source| ReportError::Read {
        path: log.to_path_buf(),
        source,
    })?;
    let contents = parse(&bytes).map_err(|source| ReportError::Log {
        path: log.to_path_buf(),
        source,
    })?;
    if contents.intervals.is_empty() {
        return Err(ReportError::NoIntervals {
            path: log.to_path_buf(),
        });
    }
    std::fs::create_dir_all(out_dir).map_err(|source| ReportError::Write {
        path: out_dir.to_path_buf(),
        source,
    })?;
    build(&contents, log, out_dir)
}

fn write_file(path: PathBuf, text: &str, files: &mut Vec<PathBuf>) -> Result<(), ReportError> {
    std::fs::write(&path, text).map_err(|source| ReportError::Write {
        path: path.clone(),
        source,
    })?;
    files.push(path);
    Ok(())
}

fn build(contents: &LogContents, log: &Path, out: &Path) -> Result<Report, ReportError> {
    let merged = contents.merged_by_tag();
    let mut report = Report {
        truncated_tail: contents.truncated_tail,
        ..Default::default()
    };
    let span_s = contents
        .intervals
        .iter()
        .map(|i| (i.start + i.duration).as_secs_f64())
        .fold(0.0, f64::max);
    let mut summary = format!(
        "{} - {} intervals over {span_s:.1} s\n{:<22} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
        log.display(),
        contents.intervals.len(),
        "stage",
        "count",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max"
    );

    // Latency stages, in pipeline order, on one plot in one unit.
    let stages: Vec<(Stage, &Histogram<u64>)> = Stage::ALL
        .iter()
        .filter_map(|s| merged.get(&Some(s.tag().to_string())).map(|h| (*s, h)))
        .filter(|(_, h)| !h.is_empty())
        .collect();
    if !stages.is_empty() {
        let max = stages.iter().map(|(_, h)| h.max()).max().unwrap_or(0);
        let (per_unit, unit) = time_unit(max);
        for (s, h) in &stages {
            summary.push_str(&summary_row(s.label(), h, per_unit, unit));
            let path = out.join(format!("{}.hgrm", s.tag()));
            write_file(path, &hgrm_text(h, per_unit), &mut report.files)?;
        }
        let series: Vec<Series> = stages
            .iter()
            .map(|(s, h)| Series {
                label: s.label().to_string(),
                histogram: h,
            })
            .collect();
        let y_label = format!("latency ({unit})");
        let spec = PlotSpec {
            title: "Ground-station latency by percentile",
            y_label: &y_label,
            value_per_unit: per_unit,
            unit,
        };
        let (png, svg) = (
            out.join("latency_percentiles.png"),
            out.join("latency_percentiles.svg"),
        );
        percentile_plot(&series, &spec, &png, &svg)?;
        report.files.extend([png, svg]);
    }

    // Pose errors against the references, human units (mm, deg), one plot each.
    let accuracy = [
        (
            POSITION_TAG,
            "position error",
            1e3,
            "mm",
            "accuracy_position",
        ),
        (
            ANGLE_TAG,
            "attitude error",
            1e6 / 180.0 * std::f64::consts::PI,
            "deg",
            "accuracy_attitude",
        ),
    ];
    for (tag, name, per_unit, unit, file) in accuracy {
        let Some(h) = merged.get(&Some(tag.to_string())).filter(|h| !h.is_empty()) else {
            continue;
        };
        summary.push_str(&summary_row(name, h, per_unit, unit));
        write_file(
            out.join(format!("{tag}.hgrm")),
            &hgrm_text(h, per_unit),
            &mut report.files,
        )?;
        let y_label = format!("{name} ({unit})");
        let title = format!("Pose {name} vs reference by percentile");
        let spec = PlotSpec {
            title: &title,
            y_label: &y_label,
            value_per_unit: per_unit,
            unit,
        };
        let series = [Series {
            label: name.to_string(),
            histogram: h,
        }];
        let (png, svg) = (
            out.join(format!("{file}.png")),
            out.join(format!("{file}.svg")),
        );
        percentile_plot(&series, &spec, &png, &svg)?;
        report.files.extend([png, svg]);
    }

    // Tags this version does not know are still summarised, in their raw unit.
    for (tag, h) in &merged {
        let known = tag
            .as_deref()
            .is_some_and(|t| Stage::from_tag(t).is_some() || t == POSITION_TAG || t == ANGLE_TAG);
        if !known && !h.is_empty() {
            let name = tag.as_deref().unwrap_or("(untagged)");
            summary.push_str(&summary_row(name, h, 1.0, "(raw)"));
        }
    }
    if contents.truncated_tail {
        summary.push_str("note: the log's last line was cut short and was skipped\n");
    }
    write_file(out.join("summary.txt"), &summary, &mut report.files)?;
    report.summary = summary;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interval_log::IntervalLog;
    use crate::latency::{new_histogram, record};
    use std::time::{Duration, SystemTime};

    #[test]
    fn a_log_becomes_plots_tables_and_a_summary() {
        let dir = tempfile::tempdir().unwrap();
        let log_path = dir.path().join("run.hlog");
        let mut log = IntervalLog::create(Vec::new(), SystemTime::now(), "report test").unwrap();
        for second in 0..3u64 {
            let mut est = new_histogram();
            let mut total = new_histogram();
            let mut pos = new_histogram();
            for i in 1..=100u64 {
                record(&mut est, 1_000_000 + i * 1_000); // 1.001 .. 1.1 ms
                record(&mut total, 3_000_000 + i * 1_000);
                record(&mut pos, 500 + i); // um
            }
            let t = Duration::from_secs(second);
            let d = Duration::from_secs(1);
            log.write(Stage::Estimation.tag(), &est, t, d).unwrap();
            log.write(Stage::CaptureToPose.tag(), &total, t, d).unwrap();
            log.write(POSITION_TAG, &pos, t, d).unwrap();
            log.write("custom_tag", &pos, t, d).unwrap();
        }
        std::fs::write(&log_path, log.into_inner()).unwrap();
        let out = dir.path().join("report");
        let r = run(&log_path, &out).unwrap();
        for f in [
            "latency_percentiles.png",
            "latency_percentiles.svg",
            "estimation.hgrm",
            "capture_to_pose.hgrm",
            "accuracy_position.png",
            "summary.txt",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        assert!(!out.join("accuracy_attitude.png").exists());
        // 300 estimation samples, max 1.1 ms, shown in ms (the largest stage is 3.1 ms).
        let row = r
            .summary
            .lines()
            .find(|l| l.starts_with("estimation"))
            .unwrap();
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols[1], "300");
        assert_eq!(cols.last(), Some(&"ms"));
        let max: f64 = cols[6].parse().unwrap();
        assert!((max - 1.1).abs() < 0.002, "{row}");
        assert!(r.summary.contains("custom_tag"));
        let hgrm = std::fs::read_to_string(out.join("estimation.hgrm")).unwrap();
        assert!(hgrm.contains("Total count    =          300"));
    }

    #[test]
    fn missing_or_empty_logs_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.hlog");
        assert!(matches!(
            run(&missing, dir.path()),
            Err(ReportError::Read { .. })
        ));
        let empty = dir.path().join("empty.hlog");
        std::fs::write(&empty, "#just a comment\n").unwrap();
        let e = run(&empty, dir.path()).unwrap_err();
        assert!(matches!(e, ReportError::NoIntervals { .. }));
        assert!(e.to_string().contains("empty.hlog"));
    }
}
