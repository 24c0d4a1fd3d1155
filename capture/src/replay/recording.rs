//! A recorded set on disk: `DIR/frames/*.png` and, when present, `DIR/truth.csv`.
//!
//! The PNG bytes are read into memory at start (a few hundred kB a frame), so the
//! publish loop never waits on the disk; decoding happens per frame (paced mode) or
//! all up front (as fast as possible).

use std::path::{Path, PathBuf};

use anyhow::Context;
use estimator::records::{self, FrameKind, TruthRow};
use estimator::Pose;

/// One frame of a recording.
pub struct RecordedFrame {
    /// Frame number (file name, or `frame` of truth.csv).
    pub index: u64,
    /// Recorded time (truth.csv `t_ns`), or `index` frame periods without truth.
    pub t_ns: u64,
    pub path: PathBuf,
    pub png: Vec<u8>,
    /// The true pose, when truth.csv has this frame.
    pub truth: Option<(FrameKind, Pose)>,
}

/// A recording, frames in file-name order.
pub struct Recording {
    pub dir: PathBuf,
    pub frames: Vec<RecordedFrame>,
    pub has_truth: bool,
}

/// Frame period assumed when a recording has no truth.csv (the samples' 20 Hz).
pub const DEFAULT_PERIOD_NS: u64 = 50_000_000;

impl Recording {
    /// Reads the frame list, the PNG bytes and truth.csv (a missing truth.csv is
    /// fine; a malformed one is an error, since its times would pace the replay).
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        let list = records::list_frames(dir)
            .with_context(|| format!("listing the frames of {}", dir.display()))?;
        if list.is_empty() {
            anyhow::bail!(
                "{}: no PNG frames (expected DIR/frames/*.png)",
                dir.display()
            );
        }
        let truth_path = dir.join("truth.csv");
        let truth: Vec<TruthRow> = if truth_path.is_file() {
            records::read_truth(&truth_path)?
        } else {
            Vec::new()
        };
        let mut frames = Vec::with_capacity(list.len());
        for (i, (index, path)) in list.into_iter().enumerate() {
            // An unreadable file is kept as an empty frame: it is published flagged
            // corrupt, so the frame count and timing stay those of the recording.
            let png = std::fs::read(&path).unwrap_or_else(|e| {
                eprintln!("replay: cannot read {}: {e}", path.display());
                Vec::new()
            });
            let row = truth.iter().find(|r| r.frame == index);
            frames.push(RecordedFrame {
                index,
                t_ns: row.map_or(i as u64 * DEFAULT_PERIOD_NS, |r| r.t_ns),
                path,
                png,
                truth: row.map(|r| (r.kind, r.pose)),
            });
        }
        if frames.windows(2).any(|w| w[1].t_ns < w[0].t_ns) {
            anyhow::bail!("{}: t_ns goes backwards", truth_path.display());
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            has_truth: !truth.is_empty(),
            frames,
        })
    }

    /// Time from the first frame to one period after the last: one pass of a loop.
    pub fn duration_ns(&self) -> u64 {
        pass_duration_ns(self.frames.iter().map(|f| f.t_ns))
    }
}

/// One pass of a loop over frames stamped `times` (in order): first to last plus
/// one mean period (the default period for a single frame; never 0).
pub(crate) fn pass_duration_ns(mut times: impl ExactSizeIterator<Item = u64>) -> u64 {
    let n = times.len() as u64;
    let first = times.next().unwrap_or(0);
    let last = times.last().unwrap_or(first).max(first);
    let period = if n > 1 {
        (last - first) / (n - 1)
    } else {
        DEFAULT_PERIOD_NS
    };
    last - first + period.max(1)
}
