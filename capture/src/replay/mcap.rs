//! An MCAP recording as a replay input: its `foxglove.RawImage` or
//! `foxglove.CompressedImage` frames, their times, and the truth on its `/reference`
//! channel.
//!
//! The file is scanned once at load (one decompression pass, nothing kept but the
//! frame times and the reference poses), so setup errors show before the first
//! frame and the replay knows its length and pacing; each pass then streams the
//! file again, one chunk in memory, and the frames are converted straight into the
//! loaned shared-memory slices.
//!
//! Pacing follows the images' own timestamps, their capture times (what `record`
//! and `synth record --mcap` write): they are the camera's cadence, while the log
//! times carry the recorder's scheduling jitter. A recording whose image stamps are
//! missing or go backwards is paced by its log times, and failing those at 20 Hz.
//! A frame's truth is the `/reference` pose stamped within
//! [`REFERENCE_TOLERANCE_NS`] of its capture time (`record` stamps the reference of
//! a frame with the frame's capture time, so they match exactly).
//!
//! Malformed messages (an image with a bad encoding or geometry, broken protobuf or
//! JSON, a pose that is not one) are skipped, counted and named once at load; so are
//! damaged chunks (a chunk CRC that does not match: bit flips), whose frames are
//! lost but not replayed wrong; a damaged file structure (a recording cut short, a
//! corrupt length) ends every pass where it is.

use std::path::{Path, PathBuf};

use estimator::Pose;
use nalgebra::Vector3;

use crate::mcap_source::{read_mcap, McapImage, McapItem, McapMessages, McapSourceError};

use super::recording::DEFAULT_PERIOD_NS;

/// The channel whose poses are the truth of the frames.
pub const REFERENCE_TOPIC: &str = "/reference";

/// Largest distance between a frame's capture time and its reference's time.
pub const REFERENCE_TOLERANCE_NS: u64 = 1_000_000;

/// One good frame of the recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct McapEntry {
    /// Pacing time, ns (capture stamp, else log time, else frame periods).
    pub t_ns: u64,
    pub truth: Option<Pose>,
}

/// An MCAP recording, scanned.
pub struct McapRecording {
    pub path: PathBuf,
    /// The good frames, in file order.
    pub frames: Vec<McapEntry>,
    /// Reference poses found.
    pub references: usize,
    /// Messages skipped as malformed (images and poses).
    pub skipped: u64,
    /// Where the file structure broke, if it did (the frames after it are lost).
    pub damaged: Option<String>,
    /// Chunks skipped whole as damaged (bad CRC, undecodable); their frames are lost.
    pub damaged_chunks: u64,
}

/// What the scan keeps of a frame before pacing and truth are settled.
struct Scanned {
    t_ns: u64,
    log_ns: u64,
}

impl McapRecording {
    /// Scans the file. A missing or unreadable file, or one without a single good
    /// frame, is an error; malformed messages are reported on stderr and skipped.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let mut scanned = Vec::new();
        let mut refs: Vec<(u64, Pose)> = Vec::new();
        let mut skipped = 0u64;
        let mut damaged = None;
        let mut damaged_chunks = 0u64;
        // The errors name the file and carry their cause in the message.
        let messages = read_mcap(path).map_err(|e| anyhow::anyhow!("{e}"))?;
        for item in messages {
            match item {
                Ok(McapItem::Image(img)) => scanned.push(Scanned {
                    t_ns: img.t_ns,
                    log_ns: img.log_ns,
                }),
                Ok(McapItem::Pose(p)) if &*p.topic == REFERENCE_TOPIC => {
                    refs.push((p.t_ns, pose_of(p.position, p.wxyz)))
                }
                Ok(McapItem::Pose(_)) => {}
                Err(e) if e.is_message() => {
                    eprintln!("replay: skipping {e}");
                    skipped += 1;
                }
                Err(e) if e.goes_on() => {
                    eprintln!("replay: {e}");
                    damaged_chunks += 1;
                }
                Err(e) => {
                    let why = match &e {
                        McapSourceError::Mcap { source, .. } => source.to_string(),
                        McapSourceError::Io { source, .. } => source.to_string(),
                        McapSourceError::Damaged { source, .. } => source.to_string(),
                        other => other.to_string(),
                    };
                    let data_crc = matches!(
                        &e,
                        McapSourceError::Mcap {
                            source: mcap::McapError::BadDataCrc { .. },
                            ..
                        }
                    );
                    if data_crc {
                        // At the end of the data section: every readable frame is in.
                        eprintln!(
                            "replay: {}: {why}: {}",
                            path.display(),
                            if damaged_chunks > 0 {
                                "the damaged chunks above"
                            } else {
                                "bytes outside the checked chunks are damaged"
                            }
                        );
                    } else {
                        eprintln!(
                            "replay: {}: damaged after {} frames ({why}); replaying those",
                            path.display(),
                            scanned.len()
                        );
                    }
                    damaged = Some(why);
                }
            }
        }
        if scanned.is_empty() {
            anyhow::bail!(
                "{}: no readable frame (foxglove.RawImage rgb8, bgr8 or mono8; foxglove.CompressedImage jpeg or png)",
                path.display()
            );
        }
        refs.sort_by_key(|r| r.0);
        let times = pacing(&scanned, path);
        let frames = scanned
            .iter()
            .zip(times)
            .map(|(s, t_ns)| McapEntry {
                t_ns,
                truth: nearest(&refs, s.t_ns),
            })
            .collect();
        Ok(Self {
            path: path.to_path_buf(),
            frames,
            references: refs.len(),
            skipped,
            damaged,
            damaged_chunks,
        })
    }

    /// Whether any frame has a reference pose.
    pub fn has_truth(&self) -> bool {
        self.frames.iter().any(|f| f.truth.is_some())
    }

    /// Time from the first frame to one period after the last: one pass of a loop.
    pub fn duration_ns(&self) -> u64 {
        super::recording::pass_duration_ns(self.frames.iter().map(|f| f.t_ns))
    }

    /// The good frames of one pass, in file order, as recorded (to be converted
    /// into the loaned sample). Ends early where the file is damaged.
    pub fn pass(&self) -> anyhow::Result<McapPass<'_>> {
        Ok(McapPass {
            messages: read_mcap(&self.path).map_err(|e| anyhow::anyhow!("{e}"))?,
            entries: &self.frames,
            next: 0,
        })
    }
}

/// One pass over the frames of an [`McapRecording`].
pub struct McapPass<'a> {
    messages: McapMessages,
    entries: &'a [McapEntry],
    next: usize,
}

impl Iterator for McapPass<'_> {
    /// Index among the good frames, its entry, and the image.
    type Item = (usize, McapEntry, McapImage);

    fn next(&mut self) -> Option<Self::Item> {
        let entry = *self.entries.get(self.next)?;
        loop {
            match self.messages.next()? {
                Ok(McapItem::Image(img)) => {
                    let k = self.next;
                    self.next += 1;
                    return Some((k, entry, img));
                }
                Ok(McapItem::Pose(_)) => {}
                // Reported when the recording was loaded.
                Err(e) if e.goes_on() => {}
                Err(_) => return None,
            }
        }
    }
}

fn pose_of(position: [f64; 3], [w, x, y, z]: [f64; 4]) -> Pose {
    Pose::from_wxyz(Vector3::from(position), w, x, y, z)
}

/// The pacing times of the frames: capture stamps if they are usable (never going
/// back, not all equal), else log times, else frame periods.
fn pacing(frames: &[Scanned], path: &Path) -> Vec<u64> {
    let usable =
        |t: &[u64]| t.windows(2).all(|w| w[0] <= w[1]) && (t.len() < 2 || t[0] < t[t.len() - 1]);
    let stamps: Vec<u64> = frames.iter().map(|f| f.t_ns).collect();
    if usable(&stamps) {
        return stamps;
    }
    let logs: Vec<u64> = frames.iter().map(|f| f.log_ns).collect();
    if usable(&logs) {
        eprintln!(
            "replay: {}: image timestamps missing or out of order; pacing by log times",
            path.display()
        );
        return logs;
    }
    eprintln!(
        "replay: {}: no usable frame times; pacing at 20 Hz (or --fps)",
        path.display()
    );
    (0..frames.len() as u64)
        .map(|i| i * DEFAULT_PERIOD_NS)
        .collect()
}

/// The reference closest to `t_ns`, within the tolerance (`refs` sorted by time).
fn nearest(refs: &[(u64, Pose)], t_ns: u64) -> Option<Pose> {
    let i = refs.partition_point(|r| r.0 < t_ns);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|j| refs.get(j))
        .filter(|r| r.0.abs_diff(t_ns) <= REFERENCE_TOLERANCE_NS)
        .min_by_key(|r| r.0.abs_diff(t_ns))
        .map(|r| r.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn references_pair_with_the_nearest_frame_time_within_tolerance() {
        let p = |z: f64| Pose::from_rpy(Vector3::new(0.0, 0.0, z), 0.0, 0.0, 0.0);
        let refs = vec![(100, p(1.0)), (2_000_000, p(2.0)), (2_900_000, p(3.0))];
        assert_eq!(nearest(&refs, 100).map(|q| q.position.z), Some(1.0));
        assert_eq!(nearest(&refs, 1_000_050).map(|q| q.position.z), Some(1.0));
        assert_eq!(nearest(&refs, 2_600_000).map(|q| q.position.z), Some(3.0));
        assert_eq!(nearest(&refs, 5_000_000), None);
        assert_eq!(nearest(&[], 5), None);
    }

    #[test]
    fn pacing_falls_back_from_stamps_to_log_times_to_periods() {
        let s = |t: u64, l: u64| Scanned { t_ns: t, log_ns: l };
        let path = Path::new("x.mcap");
        assert_eq!(pacing(&[s(5, 0), s(9, 0)], path), [5, 9]);
        assert_eq!(pacing(&[s(0, 3), s(0, 7)], path), [3, 7]);
        assert_eq!(pacing(&[s(9, 7), s(5, 3)], path), [0, DEFAULT_PERIOD_NS]);
        assert_eq!(pacing(&[s(4, 4)], path), [4]);
    }
}
