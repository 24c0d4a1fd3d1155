//! The records of an MCAP file, read with every length bounded and every CRC the
//! file carries checked, so that damaged bytes are reported, never trusted.
//!
//! The mcap crate's `LinearReader` allocates what a record's length field says; a
//! chunk length of 2^62 (8 corrupt bytes) aborted the process. Here every length is
//! bounded before anything is allocated: by what is left of the file (a record
//! cannot be longer than the bytes after it) and by a configured limit
//! ([`MAX_RECORD_BYTES`] by default; it also bounds a chunk's decompressed size,
//! which the file size cannot).
//!
//! Chunks are read whole, and each goes through a reader of its own that
//! decompresses it and checks its `uncompressed_crc` (when not 0) before a single
//! record of it is handed out: a damaged chunk is skipped as a whole and reported
//! ([`RecordError::BadChunk`]), and the reading goes on with the next one. The data
//! section CRC (when not 0) is checked at the end of the data section.
//!
//! When the reading stops, [`Records::intact_end`] says where: the offset just past
//! the last whole top-level record, which is where `record --recover` looks for
//! what a killed writer left (its open chunk).

use std::fs::File;
use std::io::{self, Read};

use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

/// Default bound of one record, a chunk, and a chunk decompressed, bytes.
pub const MAX_RECORD_BYTES: usize = 256 << 20;

/// Opcode and length before every record.
const RECORD_PREFIX: usize = 1 + 8;

/// Why the records stopped, or a chunk was skipped.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{0}")]
    Io(#[source] io::Error),
    /// The file structure is broken; nothing after this point can be read.
    #[error("{0}")]
    Mcap(#[source] McapError),
    /// A length field asks for more bytes than the file has left.
    #[error(
        "a record claims {need} more bytes, the file has {left} left (corrupt length or cut short)"
    )]
    BeyondEnd { need: u64, left: u64 },
    /// One chunk is damaged (bad CRC, undecodable, malformed inside): skipped, the
    /// records after it are read.
    #[error("chunk {index}{times}: {why}; skipped")]
    BadChunk {
        /// Position among the file's chunks, from 0.
        index: u64,
        /// The chunk's message time range, when its header says it.
        times: String,
        /// Size of the chunk record in the file (opcode and length included).
        bytes: u64,
        why: McapError,
    },
}

impl RecordError {
    /// Whether the reading goes on after this error (a skipped chunk).
    pub fn is_chunk(&self) -> bool {
        matches!(self, RecordError::BadChunk { .. })
    }
}

/// The records of one MCAP file, in file order, chunks opened.
pub struct Records {
    file: File,
    /// Bytes of the file not read yet, and of the whole file.
    left: u64,
    len: u64,
    /// Offset just past the last whole top-level record read.
    intact: u64,
    outer: LinearReader,
    /// The reader of the chunk being handed out, and its message times (to name it).
    chunk: Option<(LinearReader, String)>,
    /// Chunks met so far, and the size of the last one (its whole record).
    chunks: u64,
    chunk_bytes: u64,
    limit: usize,
    done: bool,
}

impl Records {
    /// Reads `file` (positioned at its start, `len` bytes long), no record or
    /// decompressed chunk over `limit` bytes.
    pub fn new(file: File, len: u64, limit: usize) -> Self {
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_record_length_limit(limit);
        Self {
            file,
            left: len,
            len,
            intact: 0,
            outer: LinearReader::new_with_options(options),
            chunk: None,
            chunks: 0,
            chunk_bytes: 0,
            limit,
            done: false,
        }
    }

    /// Hands the next record (opcode, body) to `take`, until `take` returns a value
    /// (returned) or the file ends (`None`). An error that ends the reading is
    /// returned once, then `None`; a skipped chunk is returned and the reading goes on.
    pub fn next_with<T>(
        &mut self,
        mut take: impl FnMut(u8, &[u8]) -> Option<T>,
    ) -> Option<Result<T, RecordError>> {
        while !self.done {
            if let Some((inner, _)) = self.chunk.as_mut() {
                match inner.next_event() {
                    None => self.chunk = None,
                    // Every byte of the chunk was inserted: the rest is its end.
                    Some(Ok(LinearReadEvent::ReadRequest(_))) => inner.notify_read(0),
                    Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                        if let Some(t) = take(opcode, data) {
                            return Some(Ok(t));
                        }
                    }
                    Some(Err(why)) => {
                        let times = self.chunk.take().map(|c| c.1).unwrap_or_default();
                        return Some(Err(RecordError::BadChunk {
                            index: self.chunks.saturating_sub(1),
                            times,
                            bytes: self.chunk_bytes,
                            why,
                        }));
                    }
                }
                continue;
            }
            let event = match self.outer.next_event()? {
                Ok(e) => e,
                Err(e) => return self.fail(RecordError::Mcap(e)),
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    // Bounded by the file before the reader allocates a byte for it.
                    if need as u64 > self.left {
                        let left = self.left;
                        let need = need as u64;
                        return self.fail(RecordError::BeyondEnd { need, left });
                    }
                    match self.file.read(self.outer.insert(need)) {
                        Ok(n) => {
                            self.left = self.left.saturating_sub(n as u64);
                            self.outer.notify_read(n);
                        }
                        Err(e) => return self.fail(RecordError::Io(e)),
                    }
                }
                LinearReadEvent::Record { opcode, data } if opcode == op::CHUNK => {
                    // The reader asks for exactly the bytes of the record it reads, so
                    // what was read of the file ends where this record ends.
                    self.intact = self.len.saturating_sub(self.left);
                    let mut inner = chunk_reader(self.limit);
                    let len = data.len() as u64;
                    let buf = inner.insert(RECORD_PREFIX + data.len());
                    buf[0] = op::CHUNK;
                    buf[1..RECORD_PREFIX].copy_from_slice(&len.to_le_bytes());
                    buf[RECORD_PREFIX..].copy_from_slice(data);
                    inner.notify_read(RECORD_PREFIX + data.len());
                    self.chunks += 1;
                    self.chunk_bytes = (RECORD_PREFIX + data.len()) as u64;
                    self.chunk = Some((inner, chunk_times(data)));
                }
                LinearReadEvent::Record { opcode, data } => {
                    self.intact = self.len.saturating_sub(self.left);
                    if let Some(t) = take(opcode, data) {
                        return Some(Ok(t));
                    }
                }
            }
        }
        None
    }

    /// Offset just past the last whole top-level record read (a chunk counts once
    /// it was read whole, before its CRC is checked); 0 before the first record.
    /// Once the reading has stopped on a length or the end of the file, the record
    /// that could not be read starts here.
    pub fn intact_end(&self) -> u64 {
        self.intact
    }

    /// Chunks met so far (damaged ones included).
    pub fn chunks(&self) -> u64 {
        self.chunks
    }

    /// Ends the reading (the caller found the structure broken).
    pub fn stop(&mut self) {
        self.done = true;
        self.chunk = None;
    }

    fn fail<T>(&mut self, e: RecordError) -> Option<Result<T, RecordError>> {
        self.done = true;
        Some(Err(e))
    }
}

/// A reader of one chunk record, whole in memory: decompressed and CRC-checked
/// before its first record.
fn chunk_reader(limit: usize) -> LinearReader {
    LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    )
}

/// " (messages 5.000-5.120 s)" from a chunk's header (its first two fields), to
/// name it; read by hand, so a damaged header is not parsed any further here.
fn chunk_times(body: &[u8]) -> String {
    let field = |at: usize| {
        body.get(at..at + 8)
            .and_then(|b| b.try_into().ok())
            .map(u64::from_le_bytes)
    };
    match (field(0), field(8)) {
        (Some(start), Some(end)) => format!(
            " (messages {:.3}-{:.3} s)",
            start as f64 * 1e-9,
            end as f64 * 1e-9
        ),
        _ => String::new(),
    }
}
