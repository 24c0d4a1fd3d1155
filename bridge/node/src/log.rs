//! `bridge log`: the references of a running set as truth.csv rows (kind `good`), so a
//! flight's recording can be run offline with `estimator offline --reference`.

use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use estimator::records::{FrameKind, TruthRow, TRUTH_HEADER};
use estimator::Pose;
use nalgebra::Vector3;
use shm_config::{Bus, Inlet, Prefix, ReferencePose, ServiceLimits};

/// Writes every full-pose reference until SIGINT/SIGTERM, `duration` or `count`;
/// returns the rows written and the references skipped (position only, corrupt).
pub fn run(
    prefix: &Prefix,
    limits: &ServiceLimits,
    out_dir: &Path,
    duration: Option<Duration>,
    count: Option<u64>,
) -> anyhow::Result<(u64, u64)> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let path = out_dir.join("truth.csv");
    let file =
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = BufWriter::new(file);
    writeln!(w, "{TRUTH_HEADER}")?;
    let bus = Bus::new(prefix, limits, "bridge-log").context("opening the bus")?;
    let refs: Inlet<ReferencePose> = Inlet::new(&bus, &bus.references()?, None)?;
    let start = Instant::now();
    let (mut rows, mut skipped) = (0u64, 0u64);
    let mut io_error = None;
    loop {
        if bus.node().wait(Duration::from_millis(5)).is_err() {
            break;
        }
        refs.drain(|r| match truth_row(&r, rows) {
            Some(row) if io_error.is_none() => {
                if let Err(e) = writeln!(w, "{}", row.csv_line()) {
                    io_error = Some(e);
                }
                rows += 1;
            }
            Some(_) => {}
            None => skipped += 1,
        });
        if let Some(e) = io_error.take() {
            return Err(e).with_context(|| format!("writing {}", path.display()));
        }
        if duration.is_some_and(|d| start.elapsed() >= d) || count.is_some_and(|c| rows >= c) {
            break;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok((rows, skipped))
}

/// A reference as truth row `frame`; `None` for one without attitude or with bad numbers.
pub fn truth_row(r: &ReferencePose, frame: u64) -> Option<TruthRow> {
    if !r.has_attitude() {
        return None;
    }
    let [w, x, y, z] = r.quaternion_wxyz;
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let finite = r.position.iter().all(|v| v.is_finite());
    if !(finite && n.is_finite() && (0.5..1.5).contains(&n)) {
        return None;
    }
    let p = Vector3::from(r.position);
    Some(TruthRow {
        frame,
        t_ns: r.t_ns,
        kind: FrameKind::Good,
        pose: Pose::from_wxyz(p, w / n, x / n, y / n, z / n),
    })
}
