//! What a recovery kept and lost ([`RecoverReport`]), and how it reads to people.

use std::collections::BTreeMap;
use std::fmt;

/// A chunk skipped because it is damaged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LostChunk {
    /// Its position among the file's chunks, from 0, and its size in the file.
    pub index: u64,
    pub bytes: u64,
    /// Why, with its message times when its header says them.
    pub why: String,
}

/// How the file ends, as far as it could be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TailKind {
    /// After its footer: the file was complete.
    Complete,
    /// After a whole record, without summary and footer (a writer killed between
    /// two chunks, or a file cut there).
    #[default]
    AfterRecord,
    /// The data was read; the summary after it is unreadable (OUT has a new one).
    Summary,
    /// In a record other than a chunk, cut or unreadable: lost with what follows.
    Record,
    /// In a compressed chunk, cut (or of a corrupt length): its messages are lost,
    /// with what follows.
    CompressedChunk,
    /// In an uncompressed chunk, cut (or of a corrupt length): its records up to
    /// the last whole one were kept.
    UncompressedChunk,
}

/// Where and how the reading stopped.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Tail {
    pub kind: TailKind,
    /// Offset of the record the reading stopped at, and its opcode.
    pub at: u64,
    pub opcode: Option<u8>,
    /// That chunk's header is still the writer's placeholder: it was open.
    pub open: bool,
    /// Messages read out of that (uncompressed) chunk.
    pub messages: u64,
    /// Bytes from `at` on whose content is not in OUT.
    pub bytes: u64,
    /// Why the reading stopped, or the chunk's compression.
    pub detail: String,
}

/// What [`recover`] kept and lost.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RecoverReport {
    pub input_bytes: u64,
    /// Messages written to OUT, per topic.
    pub kept: BTreeMap<String, u64>,
    pub schemas: usize,
    pub channels: usize,
    pub metadata: usize,
    pub attachments: usize,
    /// Whole chunks whose CRC checked.
    pub chunks: u64,
    pub lost_chunks: Vec<LostChunk>,
    /// Messages of the damaged chunks per topic, as their message indexes count
    /// them (when those survived).
    pub lost_in_chunks: BTreeMap<String, u64>,
    /// Messages whose channel (or its schema) was lost.
    pub orphans: u64,
    pub tail: Tail,
    /// Bytes of IN whose content is not in OUT: damaged chunks, unreadable
    /// records, the cut end (the indexes and summary, rebuilt, do not count).
    pub bytes_dropped: u64,
    /// Anything else worth saying (records skipped, conflicting ids, CRCs).
    pub notes: Vec<String>,
}

impl RecoverReport {
    /// Messages written to OUT.
    pub fn messages(&self) -> u64 {
        self.kept.values().sum()
    }
}

/// Bytes in kB/MB for people.
fn size(bytes: u64) -> String {
    match bytes {
        b if b >= 1 << 20 => format!("{:.1} MB", b as f64 / (1u64 << 20) as f64),
        b if b >= 1 << 10 => format!("{:.1} kB", b as f64 / 1024.0),
        b => format!("{b} B"),
    }
}

impl fmt::Display for Tail {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (at, lost, detail) = (self.at, size(self.bytes), &self.detail);
        let how = if self.open {
            "was still open (its writer was killed)"
        } else {
            "was cut (or its length is corrupt)"
        };
        match self.kind {
            TailKind::Complete => write!(f, "the file was complete (it had its footer)"),
            TailKind::AfterRecord => write!(f, "the file ends after a whole record, no footer"),
            TailKind::Summary => write!(f, "the summary is unreadable ({detail}); rebuilt"),
            TailKind::Record => match self.opcode {
                Some(o) => write!(
                    f,
                    "record {o:#04x} at byte {at} cut ({detail}): {lost} lost"
                ),
                None => write!(
                    f,
                    "the file ends in a record's opcode and length: {lost} lost"
                ),
            },
            TailKind::CompressedChunk => write!(
                f,
                "the last chunk, at byte {at}, {how}; it is {detail}-compressed, so its \
                 messages cannot be decoded without its end: {lost} lost"
            ),
            TailKind::UncompressedChunk => write!(
                f,
                "the last chunk, at byte {at}, {how}; it is uncompressed: {} messages read up \
                 to its last whole record (unverified: no CRC covers them), {lost} lost",
                self.messages
            ),
        }
    }
}

impl fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (s, c, m, a) = (self.schemas, self.channels, self.metadata, self.attachments);
        writeln!(
            f,
            "kept {} messages ({s} schemas, {c} channels, {m} metadata, {a} attachments, \
             {} whole chunks):",
            self.messages(),
            self.chunks
        )?;
        for (topic, n) in &self.kept {
            writeln!(f, "  {topic}: {n}")?;
        }
        writeln!(f, "end: {}", self.tail)?;
        for c in &self.lost_chunks {
            writeln!(f, "lost: {} ({})", c.why, size(c.bytes))?;
        }
        for (topic, n) in &self.lost_in_chunks {
            writeln!(
                f,
                "lost: {n} messages on {topic} in those chunks (their indexes say)"
            )?;
        }
        if self.orphans > 0 {
            writeln!(f, "lost: {} messages whose channel was lost", self.orphans)?;
        }
        for n in &self.notes {
            writeln!(f, "note: {n}")?;
        }
        let (dropped, of) = (size(self.bytes_dropped), size(self.input_bytes));
        write!(
            f,
            "dropped {dropped} of {of} (bytes of IN whose content is not in OUT)"
        )
    }
}
