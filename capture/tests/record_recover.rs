//! `record --recover` on recordings killed the ways a recorder dies: cut at every
//! kind of point, left as a killed writer leaves them (no footer, the open chunk's
//! length u64::MAX), bit flips inside a chunk. Every time mcap's standard reader
//! opens the recovered file whole, and its messages are exactly those of the
//! intact chunks (and of the cut uncompressed chunk's whole records), in order.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::{BufWriter, Cursor, Seek, SeekFrom, Write};
use std::path::Path;
use std::process::Command;
use std::rc::Rc;

use capture::record::{ChunkPolicy, Compression, Recorder};
use capture::record_recover::{recover, RecoverError, RecoverReport, TailKind};
use mcap::records::op;
use shm_config::{ControlCommand, FrameHeader, PixelFormat, PoseMsg};

/// Small chunks (about four frames each), so a short recording has many.
const POLICY: ChunkPolicy = ChunkPolicy {
    max_bytes: 16 << 10,
    max_age_ns: 1_000_000_000,
};
const FRAMES: u64 = 24;

/// A file that outlives its writer: what it holds when the recorder is forgotten
/// (never finished, never dropped) is what a SIGKILL leaves on disk.
#[derive(Clone, Default)]
struct Shared(Rc<RefCell<Cursor<Vec<u8>>>>);

impl Write for Shared {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Shared {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(pos)
    }
}

/// Frame `k` (40x30 RGB, every pixel different), its pose (every third one not
/// valid: stats only) and a command, as a running process set sends them.
fn write_frames<W: Write + Seek>(rec: &mut Recorder<W>, n: u64) {
    for k in 0..n {
        let t = 5_000_000_000 + k * 20_000_000;
        let (w, h) = (40u32, 30u32);
        let px: Vec<u8> = (0..w * h * 3)
            .map(|i| (i as u64 * 7 + k * 13) as u8)
            .collect();
        let header = FrameHeader {
            sequence: k,
            capture_ns: t,
            publish_ns: t + 100_000,
            width: w,
            height: h,
            stride: w * 3,
            pixel_format: PixelFormat::Rgb8 as u32,
            ..Default::default()
        };
        assert!(rec.write_frame(&header, &px, t + 200_000).unwrap());
        let pose = PoseMsg {
            frame_sequence: k,
            capture_ns: t,
            publish_ns: t + 2_000_000,
            position: [0.01 * k as f64, 0.1, 0.8],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            valid: (k % 3 != 0) as u8,
            ..Default::default()
        };
        rec.write_pose(&pose, t + 2_100_000).unwrap();
        let command = ControlCommand {
            sequence: k,
            t_ns: t + 3_000_000,
            publish_ns: t + 3_100_000,
            thrust: 19.0 + 0.01 * k as f64,
            ..Default::default()
        };
        rec.write_command(&command, t + 3_200_000).unwrap();
    }
}

/// A recording of `n` frames, finished.
fn finished_after(compression: Compression, n: u64) -> Vec<u8> {
    let out = Cursor::new(Vec::new());
    let mut rec = Recorder::with_chunks(out, compression, 0, POLICY).unwrap();
    write_frames(&mut rec, n);
    rec.finish().unwrap().1.into_inner()
}

fn finished(compression: Compression) -> Vec<u8> {
    finished_after(compression, FRAMES)
}

/// The same recording killed after `n` frames: through a `BufWriter` as
/// `record_live` writes (`buffered`), or straight into the file.
fn killed(compression: Compression, n: u64, buffered: bool) -> Vec<u8> {
    fn kill<W: Write + Seek>(out: W, compression: Compression, n: u64) {
        let mut rec = Recorder::with_chunks(out, compression, 0, POLICY).unwrap();
        write_frames(&mut rec, n);
        std::mem::forget(rec);
    }
    let file = Shared::default();
    if buffered {
        let out = BufWriter::with_capacity(1 << 20, file.clone());
        kill(out, compression, n);
    } else {
        kill(file.clone(), compression, n);
    }
    file.0.take().into_inner()
}

/// A message as the standard reader gives it: topic, sequence, log and publish
/// times, data.
type Msg = (String, u32, u64, u64, Vec<u8>);

fn msg(m: &mcap::Message) -> Msg {
    let topic = m.channel.topic.clone();
    (
        topic,
        m.sequence,
        m.log_time,
        m.publish_time,
        m.data.to_vec(),
    )
}

/// Every message of `bytes` through mcap's standard readers, which must open the
/// whole file: the summary (with statistics that count them) and the stream.
fn standard_messages(bytes: &[u8]) -> Vec<Msg> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("a summary");
    let msgs: Vec<Msg> = mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| msg(&m.expect("the standard reader reads every message")))
        .collect();
    assert_eq!(summary.stats.unwrap().message_count, msgs.len() as u64);
    msgs
}

/// A chunk of a finished recording: where it is, where its data starts, and its
/// messages with the file offset where each one's record ends.
struct Chunk {
    start: u64,
    end: u64,
    data_start: u64,
    msgs: Vec<(Msg, u64)>,
}

fn chunks(bytes: &[u8]) -> Vec<Chunk> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut out = Vec::new();
    for index in &summary.chunk_indexes {
        let end = index.chunk_start_offset + index.chunk_length;
        let data_start = end - index.compressed_size;
        let mut msgs: Vec<(Msg, u64)> = Vec::new();
        for m in summary.stream_chunk(bytes, index).unwrap() {
            msgs.push((msg(&m.unwrap()), 0));
        }
        if index.compression.is_empty() {
            // Walk the records to learn where each message ends in the file.
            let (mut pos, mut k) = (data_start as usize, 0);
            while pos < end as usize {
                let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap());
                let next = pos + 9 + len as usize;
                if bytes[pos] == op::MESSAGE {
                    msgs[k].1 = next as u64;
                    k += 1;
                }
                pos = next;
            }
        }
        let start = index.chunk_start_offset;
        out.push(Chunk {
            start,
            end,
            data_start,
            msgs,
        });
    }
    out
}

/// Messages per topic.
fn per_topic<'a>(msgs: impl IntoIterator<Item = &'a Msg>) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for (topic, ..) in msgs {
        *m.entry(topic.clone()).or_default() += 1;
    }
    m
}

/// `bytes` recovered (as IN in a scratch directory): the report, and the
/// messages of OUT through the standard readers.
fn recovered(bytes: &[u8]) -> (RecoverReport, Vec<Msg>) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("killed.mcap");
    let out = dir.path().join("fixed.mcap");
    std::fs::write(&input, bytes).unwrap();
    let report = recover(&input, &out, Compression::Lz4).unwrap();
    assert_eq!(std::fs::read(&input).unwrap(), bytes, "IN is only read");
    let msgs = standard_messages(&std::fs::read(&out).unwrap());
    assert_eq!(report.kept, per_topic(&msgs), "what OUT holds");
    (report, msgs)
}

fn all(chunks: &[Chunk]) -> Vec<Msg> {
    chunks
        .iter()
        .flat_map(|c| c.msgs.iter().map(|m| m.0.clone()))
        .collect()
}

#[test]
fn a_cut_recording_keeps_every_whole_chunk_and_an_uncompressed_chunks_whole_records() {
    for compression in [Compression::Lz4, Compression::None] {
        let full = finished(compression);
        let cs = chunks(&full);
        assert!(cs.len() >= 6, "{} chunks", cs.len());
        let mut points = vec![
            ("mid-chunk", cs[3].start + (cs[3].end - cs[3].start) / 2),
            ("right after a chunk", cs[3].end),
            ("inside its message index", cs[3].end + 3),
            ("after its message index", cs[4].start),
            ("in a chunk's opcode and length", cs[4].start + 4),
            ("in a chunk's header", cs[4].start + 20),
            ("right after a chunk's header", cs[4].data_start),
        ];
        if compression == Compression::None {
            let ends: Vec<u64> = cs[4].msgs.iter().map(|m| m.1).collect();
            points.push(("mid-record", ends[1] - 5));
            points.push(("in a record's opcode and length", ends[1] + 4));
            points.push(("right after a record", ends[2]));
        }
        for (what, at) in points {
            let ctx = format!("{compression:?}, cut {what} at {at}");
            let whole: Vec<&Chunk> = cs.iter().filter(|c| c.end <= at).collect();
            let mut want: Vec<Msg> = whole
                .iter()
                .flat_map(|c| c.msgs.iter())
                .map(|m| m.0.clone())
                .collect();
            let (report, got) = recovered(&full[..at as usize]);
            // Where the content kept ends: the last whole chunk (with its message
            // indexes when they are whole too: the next chunk starts after them), or
            // the last whole record of the cut (uncompressed) chunk.
            let next_start = cs.get(whole.len()).map_or(u64::MAX, |c| c.start);
            let mut kept_end = if next_start <= at {
                next_start
            } else {
                whole.last().map_or(0, |c| c.end)
            };
            if let Some(cut) = cs.iter().find(|c| c.start < at && at < c.end) {
                kept_end = cut.start;
                let tail = &report.tail;
                assert_eq!(tail.at, cut.start, "{ctx}");
                assert!(!tail.open, "{ctx}: a finished chunk, cut");
                if at < cut.data_start {
                    assert_eq!(tail.kind, TailKind::Record, "{ctx}: {tail}");
                } else if compression == Compression::None {
                    assert_eq!(tail.kind, TailKind::UncompressedChunk, "{ctx}");
                    kept_end = cut.data_start;
                    for (m, end) in cut.msgs.iter().filter(|m| m.1 <= at) {
                        want.push(m.clone());
                        kept_end = *end;
                    }
                    assert_eq!(
                        tail.messages,
                        want.len() as u64 - whole.iter().map(|c| c.msgs.len() as u64).sum::<u64>()
                    );
                } else {
                    assert_eq!(tail.kind, TailKind::CompressedChunk, "{ctx}");
                    assert_eq!(tail.detail, "lz4");
                }
            } else if at == kept_end {
                assert_eq!(report.tail.kind, TailKind::AfterRecord, "{ctx}");
            } else {
                assert_eq!(report.tail.kind, TailKind::Record, "{ctx}: {}", report.tail);
            }
            assert!(
                got == want,
                "{ctx}: {} messages, {} expected",
                got.len(),
                want.len()
            );
            assert!(!got.is_empty(), "{ctx}");
            assert_eq!(report.bytes_dropped, at - kept_end, "{ctx}: {report}");
            assert!(report.lost_chunks.is_empty(), "{ctx}");
            assert_eq!(
                (report.schemas, report.channels, report.metadata),
                (4, 5, 1),
                "{ctx}"
            );
        }
    }
}

#[test]
fn every_cut_point_and_flipped_byte_recovers_without_panicking() {
    for compression in [Compression::Lz4, Compression::None] {
        let full = finished(compression);
        let all_msgs = all(&chunks(&full));
        let mut before = 0;
        for at in (8..=full.len()).step_by(211).chain([full.len() - 1]) {
            let (report, got) = recovered(&full[..at]);
            let ctx = format!("{compression:?} cut at {at}: {report}");
            assert!(got[..] == all_msgs[..got.len()], "{ctx}");
            assert!(got.len() >= before, "{ctx}: more bytes, fewer messages");
            assert!(report.bytes_dropped <= at as u64, "{ctx}");
            before = got.len();
        }
        let (report, got) = recovered(&full);
        let r = (report.tail.kind, report.bytes_dropped);
        assert_eq!(r, (TailKind::Complete, 0));
        assert!(got == all_msgs);
        // Any byte flipped (headers, lengths, CRCs, data): never a panic, always a
        // file the standard reader opens, holding recorded messages only.
        for at in (8..full.len()).step_by(97) {
            let mut bytes = full.clone();
            bytes[at] ^= 0x5a;
            let (report, got) = recovered(&bytes);
            let ctx = format!("{compression:?}, byte {at} flipped: {report}");
            assert!(got.iter().all(|m| all_msgs.contains(m)), "{ctx}");
        }
    }
}

#[test]
fn a_killed_recorder_loses_only_its_open_chunk() {
    // Compressed, through a BufWriter as `record_live` writes: the open chunk is
    // in the writer's buffer or half in the file, its length the placeholder.
    let n = 19;
    let twin = finished_after(Compression::Lz4, n);
    let cs = chunks(&twin);
    let open = cs.last().unwrap();
    let dead = killed(Compression::Lz4, n, true);
    let closed = open.start as usize;
    assert!(dead.len() > closed, "every closed chunk reached the file");
    assert!(dead[..closed] == twin[..closed], "closed chunks are whole");
    assert_eq!(dead[closed], op::CHUNK);
    let len = &dead[closed + 1..closed + 9];
    assert_eq!(len, u64::MAX.to_le_bytes(), "the writer's placeholder");
    // The fault: standard readers reject what a killed recorder leaves.
    assert!(!matches!(mcap::Summary::read(&dead), Ok(Some(_))));
    assert!(mcap::MessageStream::new(&dead).map_or(true, |mut s| s.any(|m| m.is_err())));

    let (report, got) = recovered(&dead);
    let want = all(&cs[..cs.len() - 1]);
    assert!(
        got == want,
        "{} messages, {} expected",
        got.len(),
        want.len()
    );
    let t = &report.tail;
    assert_eq!((t.kind, t.open), (TailKind::CompressedChunk, true));
    assert_eq!(report.tail.at, open.start);
    assert_eq!(report.bytes_dropped, dead.len() as u64 - open.start);
    assert_eq!(report.chunks as usize, cs.len() - 1);
    assert!(report.to_string().contains("still open"), "{report}");

    // Uncompressed, straight into the file: the open chunk's records are all there.
    let dead = killed(Compression::None, n, false);
    let twin_none = chunks(&finished_after(Compression::None, n));
    let (report, got) = recovered(&dead);
    assert!(got == all(&twin_none), "every message written is kept");
    let open = twin_none.last().unwrap();
    let t = &report.tail;
    assert_eq!((t.kind, t.open), (TailKind::UncompressedChunk, true));
    let n_open = open.msgs.len() as u64;
    assert_eq!((t.messages, report.bytes_dropped), (n_open, 0));
    // ... and cut inside its last record: all but that message.
    let (report, got) = recovered(&dead[..dead.len() - 7]);
    let want = all(&twin_none);
    assert!(got[..] == want[..want.len() - 1]);
    let last_record = open.msgs.last().map(|m| m.0 .4.len() as u64 + 31);
    assert_eq!(report.bytes_dropped, last_record.unwrap() - 7);

    // Killed before its first message: the schemas, channels and metadata were flushed.
    let (report, got) = recovered(&killed(Compression::Lz4, 0, true));
    assert!(got.is_empty());
    let r = &report;
    assert_eq!((r.schemas, r.channels, r.metadata), (4, 5, 1));
    assert_eq!((r.tail.kind, r.bytes_dropped), (TailKind::AfterRecord, 0));
}

#[test]
fn bit_flips_inside_a_middle_chunk_lose_that_chunk_only() {
    for (compression, dead) in [
        (Compression::Lz4, false),
        (Compression::None, false),
        (Compression::Lz4, true),
    ] {
        let fresh = [finished(compression), killed(compression, FRAMES, true)];
        let mut bytes = fresh[dead as usize].clone();
        let cs = chunks(&finished(compression));
        let k = cs.len() / 2;
        let c = &cs[k];
        let at = (c.data_start + (c.end - c.data_start) * 3 / 4) as usize;
        bytes[at] ^= 0x24;
        bytes[at + 40] ^= 0x81;
        let (report, got) = recovered(&bytes);
        let ctx = format!("{compression:?}, killed {dead}: {report}");
        let mut want = all(&cs[..k]);
        let last = if dead { cs.len() - 1 } else { cs.len() };
        want.extend(all(&cs[k + 1..last]));
        assert!(got == want, "{ctx}");
        assert_eq!(report.lost_chunks.len(), 1, "{ctx}");
        let lost = &report.lost_chunks[0];
        let size = c.end - c.start;
        assert_eq!((lost.index, lost.bytes), (k as u64, size), "{ctx}");
        let in_chunk: Vec<Msg> = c.msgs.iter().map(|m| m.0.clone()).collect();
        assert_eq!(report.lost_in_chunks, per_topic(&in_chunk), "{ctx}");
        // Finished, the data section's CRC fails too: the reading ends there.
        let kinds = [TailKind::Summary, TailKind::CompressedChunk];
        assert_eq!(report.tail.kind, kinds[dead as usize], "{ctx}");
        let open = [0, bytes.len() as u64 - cs[cs.len() - 1].start][dead as usize];
        assert_eq!(report.bytes_dropped, size + open, "{ctx}");
    }
}

#[test]
fn out_equal_to_in_is_refused_and_bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = d.join("run.mcap");
    let bytes = killed(Compression::Lz4, 10, true);
    std::fs::write(&input, &bytes).unwrap();
    std::fs::hard_link(&input, d.join("link.mcap")).unwrap();
    for out in [
        input.clone(),
        d.join(".").join("run.mcap"),
        d.join("link.mcap"),
    ] {
        let e = recover(&input, &out, Compression::Lz4).unwrap_err();
        assert!(matches!(e, RecoverError::SameFile { .. }), "{out:?}: {e}");
        assert!(e.to_string().contains("is IN"), "{e}");
    }
    assert_eq!(std::fs::read(&input).unwrap(), bytes, "IN untouched");

    let missing = recover(&d.join("none.mcap"), &d.join("o1.mcap"), Compression::Lz4).unwrap_err();
    assert!(matches!(missing, RecoverError::Io { .. }), "{missing}");
    assert!(missing.to_string().contains("opening"), "{missing}");
    assert!(missing.to_string().contains("none.mcap"), "{missing}");
    for (name, content) in [
        ("text.mcap", &b"hello, not an mcap file"[..]),
        ("empty.mcap", b""),
    ] {
        std::fs::write(d.join(name), content).unwrap();
        let e = recover(&d.join(name), &d.join("o2.mcap"), Compression::Lz4).unwrap_err();
        assert!(matches!(e, RecoverError::NotMcap { .. }), "{e}");
        let e = e.to_string();
        assert!(e.contains(name) && e.contains("not an MCAP"), "{e}");
    }
    let e = recover(&input, &d.join("no/such/dir.mcap"), Compression::Lz4).unwrap_err();
    assert!(matches!(e, RecoverError::Io { .. }), "{e}");
    // No output, and no temporary file, after any of these.
    let mut names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["empty.mcap", "link.mcap", "run.mcap", "text.mcap"]);
}

#[test]
fn the_record_binary_recovers_and_its_help_teaches_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("killed.mcap");
    let out = dir.path().join("fixed.mcap");
    std::fs::write(&input, killed(Compression::Lz4, FRAMES, true)).unwrap();
    let record = |args: &[&Path]| {
        Command::new(env!("CARGO_BIN_EXE_record"))
            .arg("--recover")
            .args(args)
            .output()
            .unwrap()
    };
    let run = record(&[&input, &out]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("kept") && stdout.contains("/camera/image") && stdout.contains("lost"),
        "{stdout}"
    );
    standard_messages(&std::fs::read(&out).unwrap());
    let same = record(&[&input, &input]);
    assert_eq!(same.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&same.stderr).contains("is IN"));
    let help = Command::new(env!("CARGO_BIN_EXE_record"))
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("--recover <IN> <OUT>")
            && help.contains("record --recover killed.mcap fixed.mcap"),
        "{help}"
    );
}

#[test]
fn the_python_mcap_reader_opens_a_recovered_file() {
    let has_mcap = Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_mcap {
        eprintln!("SKIPPED: python3 with the `mcap` module is not here (pip install mcap)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("killed.mcap");
    let out = dir.path().join("fixed.mcap");
    std::fs::write(&input, killed(Compression::Lz4, FRAMES, true)).unwrap();
    let report = recover(&input, &out, Compression::Lz4).unwrap();
    // The indexed reader (summary, chunk indexes) and the streaming one with CRCs checked.
    let script = r#"
import sys
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    indexed = sum(1 for _ in reader.iter_messages())
with open(sys.argv[1], "rb") as f:
    streamed = sum(1 for r in StreamReader(f, validate_crcs=True).records if isinstance(r, Message))
print(indexed, streamed, summary.statistics.message_count)
"#;
    let run = Command::new("python3")
        .args(["-c", script])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let n = report.messages();
    assert_eq!(stdout.trim(), format!("{n} {n} {n}"));
}

#[test]
fn attachments_are_copied_when_their_crc_checks() {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let attachment = mcap::Attachment {
        log_time: 7,
        create_time: 8,
        name: "calibration.toml".into(),
        media_type: "text/plain".into(),
        data: std::borrow::Cow::Borrowed(b"fx = 612.5\n"),
    };
    w.attach(&attachment).unwrap();
    w.finish().unwrap();
    let full = w.into_inner().into_inner();
    let summary = mcap::Summary::read(&full).unwrap().unwrap();
    let at = summary.attachment_indexes[0].offset as usize;
    // Cut before the summary (as a kill would), then also with one data byte flipped.
    let cut = &full[..at + 200];
    let (report, _) = recovered(cut);
    assert_eq!(report.attachments, 1, "{report}");
    let mut flipped = cut.to_vec();
    let len = summary.attachment_indexes[0].length as usize;
    flipped[at + len - 6] ^= 1; // in its data, before its CRC
    let (report, _) = recovered(&flipped);
    assert_eq!(report.attachments, 0, "{report}");
    assert!(
        report.notes.iter().any(|n| n.contains("CRC failed")),
        "{report}"
    );
}
