//! The two kinds of recording replay reads (a PNG directory, an MCAP file), seen
//! the same way: a list of frame times, truth per frame, and passes that yield the
//! frames still encoded, to be decoded straight into a loaned sample.

use std::fmt;
use std::path::{Path, PathBuf};

use estimator::Pose;

use super::decode::PendingPng;
use super::mcap::McapRecording;
use super::recording::Recording;
use crate::mcap_source::McapImage;

/// What to replay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReplayInput {
    /// `DIR/frames/*.png` and, when present, `DIR/truth.csv`.
    Dir(PathBuf),
    /// An MCAP file (foxglove.RawImage frames, `/reference` truth).
    Mcap(PathBuf),
}

impl ReplayInput {
    pub fn path(&self) -> &Path {
        match self {
            ReplayInput::Dir(p) | ReplayInput::Mcap(p) => p,
        }
    }
}

impl fmt::Display for ReplayInput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReplayInput::Dir(p) => write!(f, "{}", p.display()),
            ReplayInput::Mcap(p) => write!(f, "{} (MCAP)", p.display()),
        }
    }
}

/// A loaded recording.
pub enum Recorded {
    Dir(Recording),
    Mcap(McapRecording),
}

/// One frame of a pass, not decoded yet.
pub struct PassFrame<'a> {
    /// Index in the recording (file name or truth.csv `frame`; the position among
    /// the good frames of an MCAP file).
    pub index: u64,
    /// Recorded time, ns (paces the replay).
    pub t_ns: u64,
    pub truth: Option<Pose>,
    /// Names the frame in messages.
    pub what: String,
    pixels: Pixels<'a>,
}

enum Pixels<'a> {
    Png(&'a [u8]),
    Image(McapImage),
}

/// A frame whose size is known, ready to be decoded into a buffer of that size.
/// (One lives on the stack per frame, briefly: the PNG reader's size is no cost.)
#[allow(clippy::large_enum_variant)]
pub enum Opened<'a> {
    Png(PendingPng<'a>),
    Image(&'a McapImage),
}

impl Opened<'_> {
    pub fn size(&self) -> (u32, u32) {
        match self {
            Opened::Png(p) => (p.width(), p.height()),
            Opened::Image(i) => (i.width, i.height),
        }
    }

    /// Decodes or converts into `out` (packed RGB8 of [`Self::size`]).
    pub fn fill(self, out: &mut [u8]) -> Result<(), String> {
        match self {
            Opened::Png(p) => p.decode_into(out).map_err(|e| e.to_string()),
            Opened::Image(i) => i.write_rgb(out),
        }
    }
}

impl PassFrame<'_> {
    /// Reads the frame's header (its size), or says why it cannot be decoded.
    pub fn open(&self) -> Result<Opened<'_>, String> {
        match &self.pixels {
            Pixels::Png(bytes) => PendingPng::open(bytes, &self.what)
                .map(Opened::Png)
                .map_err(|e| e.to_string()),
            Pixels::Image(img) => Ok(Opened::Image(img)),
        }
    }
}

impl Recorded {
    /// Loads (a directory) or scans (an MCAP file) the recording.
    pub fn load(input: &ReplayInput) -> anyhow::Result<Self> {
        Ok(match input {
            ReplayInput::Dir(d) => Recorded::Dir(Recording::load(d)?),
            ReplayInput::Mcap(f) => Recorded::Mcap(McapRecording::load(f)?),
        })
    }

    /// Frames of one pass.
    pub fn len(&self) -> usize {
        match self {
            Recorded::Dir(r) => r.frames.len(),
            Recorded::Mcap(r) => r.frames.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Recorded time of the first frame, ns.
    pub fn first_t_ns(&self) -> u64 {
        match self {
            Recorded::Dir(r) => r.frames.first().map_or(0, |f| f.t_ns),
            Recorded::Mcap(r) => r.frames.first().map_or(0, |f| f.t_ns),
        }
    }

    /// One pass at the recorded rate, ns.
    pub fn duration_ns(&self) -> u64 {
        match self {
            Recorded::Dir(r) => r.duration_ns(),
            Recorded::Mcap(r) => r.duration_ns(),
        }
    }

    pub fn has_truth(&self) -> bool {
        match self {
            Recorded::Dir(r) => r.has_truth,
            Recorded::Mcap(r) => r.has_truth(),
        }
    }

    /// Messages skipped as malformed when loading (MCAP only; a bad PNG is
    /// published flagged corrupt instead, in its place).
    pub fn skipped(&self) -> u64 {
        match self {
            Recorded::Dir(_) => 0,
            Recorded::Mcap(r) => r.skipped,
        }
    }

    /// Chunks skipped whole as damaged when loading (MCAP only).
    pub fn damaged_chunks(&self) -> u64 {
        match self {
            Recorded::Dir(_) => 0,
            Recorded::Mcap(r) => r.damaged_chunks,
        }
    }

    /// The frames of one pass, in order.
    pub fn pass(&self) -> anyhow::Result<Box<dyn Iterator<Item = PassFrame<'_>> + '_>> {
        Ok(match self {
            Recorded::Dir(r) => Box::new(r.frames.iter().map(|f| PassFrame {
                index: f.index,
                t_ns: f.t_ns,
                truth: f.truth.map(|t| t.1),
                what: f.path.display().to_string(),
                pixels: Pixels::Png(&f.png),
            })),
            Recorded::Mcap(r) => {
                let name = r.path.display().to_string();
                Box::new(r.pass()?.map(move |(k, entry, img)| PassFrame {
                    index: k as u64,
                    t_ns: entry.t_ns,
                    truth: entry.truth,
                    what: format!("{name} frame {k}"),
                    pixels: Pixels::Image(img),
                }))
            }
        })
    }
}
