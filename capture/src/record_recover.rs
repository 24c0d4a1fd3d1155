//! `record --recover IN OUT`: a valid MCAP file out of a damaged or cut one.
//!
//! A killed recorder leaves a file that standard readers reject: no data end,
//! summary or footer, and its open chunk still carries the writer's placeholder
//! length (u64::MAX). [`recover`] reads IN with the bounded, CRC-checking reader of
//! replay ([`Records`]: no length is trusted beyond the file, a chunk whose CRC
//! fails is skipped whole) and writes everything it could read intact into OUT
//! with mcap's `Writer`, which adds the summary and footer: the header's profile,
//! every schema, channel, metadata and attachment (its CRC checked), and every message
//! of every whole chunk whose CRC checks, with their ids, times and sequences, in
//! file order. Where the reading stops (the cut end, or a corrupt length) the
//! bytes left are looked at once more ([`Tail`]): an uncompressed chunk gives up its
//! records up to the last whole one (unverified: the chunk's CRC, if it has one,
//! covers bytes that are gone); a compressed chunk that is cut is lost, since its
//! compressed stream cannot be decoded without its end. Nothing after a corrupt
//! length is read (no resynchronisation).
//!
//! OUT is written to a temporary file beside it and renamed at the end, so a
//! failed recovery leaves no half file; OUT naming IN (the same file under any
//! name) is refused before anything is written.

use crate::mcap_source::{RecordError as ReadError, Records, MAX_RECORD_BYTES};
use crate::record::Compression;
use mcap::records::{op, Metadata, Record};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Opcode and length before every record.
const PREFIX: usize = 9;

/// Why no OUT was written.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error("OUT {out} is IN {input}: recovering into the damaged file would destroy it")]
    SameFile { input: PathBuf, out: PathBuf },
    #[error("{path} is not an MCAP file (it does not start with the MCAP magic)")]
    NotMcap { path: PathBuf },
    /// `what`: opening, reading, creating, writing (an MCAP writer's error too).
    #[error("{what} {path}: {source}")]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
}

fn mcap_at(path: &Path) -> impl FnOnce(mcap::McapError) -> RecoverError + '_ {
    move |e| io_err("writing", path)(std::io::Error::other(e))
}

fn io_err<'a>(what: &'static str, path: &'a Path) -> impl Fn(std::io::Error) -> RecoverError + 'a {
    move |source| RecoverError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

mod report;
pub use report::{LostChunk, RecoverReport, Tail, TailKind};

/// Copies every intact schema, channel, metadata, attachment and message of the
/// MCAP file `input` into a new, valid MCAP file `output` (chunks compressed as
/// `compression`), and says what was kept and lost. IN is only read.
pub fn recover(
    input: &Path,
    output: &Path,
    compression: Compression,
) -> Result<RecoverReport, RecoverError> {
    let mut file = File::open(input).map_err(io_err("opening", input))?;
    let len = file.metadata().map_err(io_err("opening", input))?.len();
    let mut magic = [0u8; 8];
    if file.read_exact(&mut magic).is_err() || &magic != MAGIC {
        let path = input.to_path_buf();
        return Err(RecoverError::NotMcap { path });
    }
    if output.is_dir() {
        let e = std::io::Error::from(std::io::ErrorKind::IsADirectory);
        return Err(io_err("writing", output)(e));
    }
    if same_file(input, output) {
        let (input, out) = (input.to_path_buf(), output.to_path_buf());
        return Err(RecoverError::SameFile { input, out });
    }
    file.seek(SeekFrom::Start(0))
        .map_err(io_err("reading", input))?;
    let mut records = Records::new(file, len, MAX_RECORD_BYTES);
    // The header first: OUT's writer writes its own at once, with IN's profile.
    let mut first = None;
    let peeked = records.next_with(|opcode, body| {
        first = Some((opcode, body.to_vec()));
        match mcap::parse_record(opcode, body) {
            Ok(Record::Header(h)) => Some(h.profile),
            _ => Some(String::new()),
        }
    });
    let (profile, pending) = match peeked {
        Some(Ok(profile)) => (profile, None),
        Some(Err(e)) => (String::new(), Some(e)),
        None => (String::new(), None),
    };
    let name = output.file_name().unwrap_or_default().to_string_lossy();
    let tmp = output.with_file_name(format!(".{name}.recover-{}", std::process::id()));
    // create_new: never clobbers a file, IN included, under the temporary name.
    let out = File::options()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(io_err("creating", &tmp))?;
    let writer = mcap::WriteOptions::new()
        .compression(match compression {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        })
        .profile(profile)
        .library(concat!(
            "groundstation-record/",
            env!("CARGO_PKG_VERSION"),
            " --recover"
        ))
        .create(BufWriter::with_capacity(1 << 20, out))
        .map_err(mcap_at(&tmp))?;
    let mut copier = Copier {
        path: tmp.clone(),
        writer,
        schemas: HashSet::new(),
        channels: HashMap::new(),
        report: RecoverReport {
            input_bytes: len,
            ..RecoverReport::default()
        },
        in_summary: false,
        complete: false,
        after_bad_chunk: false,
    };
    let result = first
        .map_or(Ok(()), |(opcode, body)| copier.record(opcode, &body))
        .and_then(|()| copier.copy(records, pending, input, len))
        .and_then(|report| copier.finish(report));
    let result = result.and_then(|report| {
        std::fs::rename(&tmp, output).map_err(io_err("writing", output))?;
        Ok(report)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Whether `out` names the file `input` (any spelling, a link): then recovering
/// would overwrite the only copy of the damaged recording. An OUT that does not
/// exist is not IN.
fn same_file(input: &Path, out: &Path) -> bool {
    let (Ok(a), Ok(b)) = (std::fs::metadata(input), std::fs::metadata(out)) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        (a.dev(), a.ino()) == (b.dev(), b.ino())
    }
    #[cfg(not(unix))]
    {
        let _ = (a, b);
        std::fs::canonicalize(input).ok() == std::fs::canonicalize(out).ok()
    }
}

/// The output, and what was read so far.
struct Copier {
    /// The temporary file written.
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: HashSet<u16>,
    channels: HashMap<u16, Arc<str>>,
    report: RecoverReport,
    /// The data end was read: what follows is the summary, rebuilt.
    in_summary: bool,
    complete: bool,
    /// The records since the last damaged chunk were its message indexes.
    after_bad_chunk: bool,
}

impl Copier {
    /// Reads the rest of `records` (the file `input`, `len` bytes; `pending`:
    /// what stopped the reading of its first record), then its tail.
    fn copy(
        &mut self,
        mut records: Records,
        mut pending: Option<ReadError>,
        input: &Path,
        len: u64,
    ) -> Result<RecoverReport, RecoverError> {
        let stopped = loop {
            let item = match pending.take() {
                Some(e) => Some(Err(e)),
                None => records.next_with(|opcode, body| self.record(opcode, body).err()),
            };
            match item {
                None => break None,
                Some(Ok(write_failed)) => return Err(write_failed),
                Some(Err(ReadError::BadChunk {
                    index,
                    times,
                    bytes,
                    why,
                })) => {
                    let why = format!("chunk {index}{times}: {why}");
                    self.report.bytes_dropped += bytes;
                    let lost = LostChunk { index, bytes, why };
                    self.report.lost_chunks.push(lost);
                    self.after_bad_chunk = true;
                }
                Some(Err(e)) => break Some(e),
            }
        };
        let lost = self.report.lost_chunks.len() as u64;
        self.report.chunks = records.chunks().saturating_sub(lost);
        let kind = if self.complete {
            TailKind::Complete
        } else if self.in_summary {
            TailKind::Summary
        } else {
            TailKind::AfterRecord
        };
        let detail = stopped.as_ref().map(|e| e.to_string()).unwrap_or_default();
        self.report.tail = Tail {
            kind,
            // The magic was checked before the reading: no record ends before it.
            at: records.intact_end().max(MAGIC.len() as u64),
            detail,
            ..Tail::default()
        };
        if stopped.is_some() && kind == TailKind::AfterRecord {
            self.tail(input, len)?;
        }
        Ok(self.report.clone())
    }

    /// One record of the file (top-level, or of a chunk whose CRC checked).
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), RecoverError> {
        let record = match mcap::parse_record(opcode, body) {
            Ok(r) => r,
            Err(e) => {
                let note = format!("a record (opcode {opcode:#04x}) does not parse: {e}");
                self.report.notes.push(note);
                self.report.bytes_dropped += (PREFIX + body.len()) as u64;
                return Ok(());
            }
        };
        if !matches!(record, Record::MessageIndex(_)) {
            self.after_bad_chunk = false;
        }
        if self.in_summary || self.complete {
            // Copies of what the data section held, and indexes: rebuilt.
            self.complete |= matches!(record, Record::Footer(_));
            return Ok(());
        }
        let (w, r, path) = (&mut self.writer, &mut self.report, &self.path);
        match record {
            Record::Schema { header: h, data } => {
                match w.add_schema_with_id(h.id, &h.name, &h.encoding, &data) {
                    Ok(_) if self.schemas.insert(h.id) => r.schemas += 1,
                    Ok(_) => {}
                    Err(e) => r.notes.push(format!("schema {} `{}`: {e}", h.id, h.name)),
                }
            }
            Record::Channel(c) => {
                let (id, topic, enc) = (c.id, &c.topic, &c.message_encoding);
                match w.add_channel_with_id(id, c.schema_id, topic, enc, &c.metadata) {
                    Ok(_) if self.channels.insert(id, topic.as_str().into()).is_none() => {
                        r.channels += 1
                    }
                    Ok(_) => {}
                    Err(e) => r.notes.push(format!("channel {id} `{topic}`: {e}")),
                }
            }
            Record::Message { header, data } => match self.channels.get(&header.channel_id) {
                Some(topic) => {
                    w.write_to_known_channel(&header, &data)
                        .map_err(mcap_at(path))?;
                    *r.kept.entry(topic.to_string()).or_default() += 1;
                }
                None => r.orphans += 1,
            },
            Record::Metadata(m) => {
                w.write_metadata(&m).map_err(mcap_at(path))?;
                r.metadata += 1;
            }
            // mcap's parser checked its CRC: a damaged one did not parse (lost, noted).
            Record::Attachment { header, data, .. } => {
                let a = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                };
                w.attach(&a).map_err(mcap_at(path))?;
                r.attachments += 1;
            }
            Record::MessageIndex(index) if self.after_bad_chunk => {
                let topic = match self.channels.get(&index.channel_id) {
                    Some(t) => t.to_string(),
                    None => format!("channel {}", index.channel_id),
                };
                *r.lost_in_chunks.entry(topic).or_default() += index.records.len() as u64;
            }
            Record::DataEnd(_) => self.in_summary = true,
            Record::Footer(_) => self.complete = true,
            Record::Unknown { opcode, .. } => {
                r.notes.push(format!("opcode {opcode:#04x}: not copied"))
            }
            // The header (its profile is OUT's), indexes, statistics: OUT has its own.
            _ => {}
        }
        Ok(())
    }

    /// What the bytes from `self.report.tail.at` to `len` hold, keeping the
    /// records of an uncompressed chunk up to the cut.
    fn tail(&mut self, input: &Path, len: u64) -> Result<(), RecoverError> {
        let at = self.report.tail.at;
        let left = len.saturating_sub(at);
        let mut file = File::open(input).map_err(io_err("reading", input))?;
        file.seek(SeekFrom::Start(at))
            .map_err(io_err("reading", input))?;
        let mut buf = Vec::new();
        file.take(left.min(MAX_RECORD_BYTES as u64))
            .read_to_end(&mut buf)
            .map_err(io_err("reading", input))?;
        self.report.bytes_dropped += left;
        let tail = &mut self.report.tail;
        tail.bytes = left;
        tail.opcode = buf.first().copied().filter(|_| buf.len() >= PREFIX);
        tail.kind = match (left, tail.opcode) {
            (0, _) => TailKind::AfterRecord,
            (_, Some(op::DATA_END)) => TailKind::Summary,
            _ => TailKind::Record,
        };
        if tail.kind == TailKind::Summary {
            // All the data was read (a damaged chunk fails the data CRC too); what
            // is left are indexes and copies, rebuilt.
            (tail.bytes, self.report.bytes_dropped) = (0, self.report.bytes_dropped - left);
            return Ok(());
        }
        // Chunk header: start, end, uncompressed size, CRC, compression, compressed size.
        let header = match buf.get(PREFIX..) {
            Some(body) if buf[0] == op::CHUNK => chunk_header(body),
            _ => None,
        };
        let Some(header) = header else {
            return Ok(());
        };
        tail.open = header.uncompressed_size == u64::MAX;
        if !header.compression.is_empty() {
            tail.kind = TailKind::CompressedChunk;
            tail.detail = header.compression;
            return Ok(());
        }
        tail.kind = TailKind::UncompressedChunk;
        let mut data = buf.get(PREFIX + header.len..).unwrap_or_default();
        if !tail.open {
            // A closed chunk's size bounds its records; past them come its indexes.
            let size = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
            data = &data[..data.len().min(size)];
        }
        let (mut pos, before) = (0usize, self.report.messages() + self.report.orphans);
        while let Some((opcode, body)) = record_at(data, pos) {
            let kind = mcap::parse_record(opcode, body);
            if !matches!(
                kind,
                Ok(Record::Schema { .. } | Record::Channel(_) | Record::Message { .. })
            ) {
                break; // not what a chunk holds: the end of its data, or garbage
            }
            self.record(opcode, body)?;
            pos += PREFIX + body.len();
        }
        let kept = ((PREFIX + header.len + pos) as u64).min(left);
        self.report.bytes_dropped -= kept;
        let r = &mut self.report;
        r.tail.messages = r.messages() + r.orphans - before;
        r.tail.bytes = left - kept;
        Ok(())
    }

    /// Writes a `recovery` metadata record (what was lost), the summary and the
    /// footer, and flushes OUT to disk.
    fn finish(mut self, report: RecoverReport) -> Result<RecoverReport, RecoverError> {
        let recovery = Metadata {
            name: "recovery".into(),
            metadata: BTreeMap::from([
                ("input_bytes".into(), report.input_bytes.to_string()),
                ("bytes_dropped".into(), report.bytes_dropped.to_string()),
                ("messages_kept".into(), report.messages().to_string()),
                ("chunks_lost".into(), report.lost_chunks.len().to_string()),
                ("end".into(), report.tail.to_string()),
            ]),
        };
        let path = self.path.clone();
        self.writer
            .write_metadata(&recovery)
            .map_err(mcap_at(&path))?;
        self.writer.finish().map_err(mcap_at(&path))?;
        let write_err = io_err("writing", &path);
        let file = self.writer.into_inner().into_inner();
        file.map_err(|e| write_err(e.into_error()))?
            .sync_all()
            .map_err(write_err)?;
        Ok(report)
    }
}

/// The header at the start of a chunk record's body: what salvaging needs of it.
struct ChunkHeader {
    uncompressed_size: u64,
    compression: String,
    /// Bytes of the header.
    len: usize,
}

fn chunk_header(body: &[u8]) -> Option<ChunkHeader> {
    let uncompressed_size = u64::from_le_bytes(body.get(16..24)?.try_into().ok()?);
    let clen = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?) as usize;
    let compression = body.get(32..32usize.checked_add(clen)?)?;
    let len = clen.checked_add(32 + 8)?;
    body.get(..len)?;
    Some(ChunkHeader {
        uncompressed_size,
        compression: String::from_utf8_lossy(compression).into_owned(),
        len,
    })
}

/// The whole record at `pos` of `data` (opcode, body), if it is all there.
fn record_at(data: &[u8], pos: usize) -> Option<(u8, &[u8])> {
    let prefix = data.get(pos..pos.checked_add(PREFIX)?)?;
    let len = usize::try_from(u64::from_le_bytes(prefix[1..].try_into().ok()?)).ok()?;
    let start = pos + PREFIX;
    Some((prefix[0], data.get(start..start.checked_add(len)?)?))
}
