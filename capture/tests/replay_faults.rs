//! Recordings with faults in them, through replay: a frame larger than the frame
//! service (PNG and MCAP), a corrupt chunk length, bit flips inside compressed
//! chunks. Each is a bad frame or a damaged chunk, named and counted; none ends the
//! process, aborts it, or replays wrong pixels.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use capture::foxglove::{encode_raw_image, raw_image_descriptor_set, timestamp, RawImage};
use capture::mcap_source::{read_mcap_limited, McapSourceError};
use capture::replay::mcap::McapRecording;
use mcap::records::MessageHeader;
use shm_config::messages::FRAME_FLAG_CORRUPT;

mod bus_tap;
use bus_tap::Tap;

/// A `w` x `h` RGB8 picture that differs in every pixel and frame `k` (noise-like,
/// so that compression keeps most bytes as literals).
fn picture(w: u32, h: u32, k: u64) -> Vec<u8> {
    let mut x = 0x9E37_79B9_7F4A_7C15u64 ^ k.wrapping_mul(0xD1B5_4A32_D192_ED03);
    (0..w as usize * h as usize * 3)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect()
}

/// An MCAP file of `pictures` (w, h, rgb), one chunk each, 20 ms apart.
fn write_mcap(
    path: &Path,
    pictures: &[(u32, u32, Vec<u8>)],
    compression: Option<mcap::Compression>,
) {
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(Some(1))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w
        .add_schema(
            capture::foxglove::RAW_IMAGE,
            "protobuf",
            &raw_image_descriptor_set(),
        )
        .unwrap();
    let channel = w
        .add_channel(schema, "/camera/image", "protobuf", &BTreeMap::new())
        .unwrap();
    for (k, (width, height, rgb)) in pictures.iter().enumerate() {
        let t = 1_000_000_000 + k as u64 * 20_000_000;
        let image = RawImage {
            timestamp: Some(timestamp(t)),
            frame_id: "camera".into(),
            width: *width,
            height: *height,
            encoding: "rgb8".into(),
            step: width * 3,
            data: Vec::new(),
        };
        let mut buf = Vec::new();
        encode_raw_image(&image, rgb, &mut buf);
        let header = MessageHeader {
            channel_id: channel,
            sequence: k as u32,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, &buf).unwrap();
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

/// Offsets and lengths of the top-level chunk records that hold a picture (the
/// writer puts the schema and channel in a chunk of their own first).
fn picture_chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
    let (mut at, mut found) = (8, Vec::new());
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == mcap::records::op::CHUNK && len > 1000 {
            found.push((at, len));
        }
        at += 9 + len;
    }
    found
}

/// Runs `replay` on `args` until `n` frames arrived, with its output.
fn replay(tap: &Tap, args: &[&std::ffi::OsStr], n: usize) -> (bus_tap::Frames, Output) {
    let child = Command::new(env!("CARGO_BIN_EXE_replay"))
        .args(args)
        .args(["--prefix", tap.prefix.as_str(), "--fps", "200"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (got, _) = tap.collect(n, Duration::from_secs(30));
    (got, child.wait_with_output().unwrap())
}

/// Frames 0 and 2 arrive whole, frame 1 (1920x1080 in a 640x480 set) flagged
/// corrupt and empty, the process ends well and says why.
fn check_oversized(got: &bus_tap::Frames, out: &Output, small: &[Vec<u8>]) {
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "replay failed: {log}");
    assert_eq!(got.len(), 3, "{log}");
    let (h, data) = &got[1];
    assert!(
        h.flags & FRAME_FLAG_CORRUPT != 0,
        "frame 1 not flagged: {h:?}"
    );
    assert_eq!((h.width, h.height, data.len()), (0, 0, 0));
    assert!(
        log.contains("1920x1080") && log.contains("max_frame_bytes"),
        "{log}"
    );
    for (i, k) in [(0, 0), (2, 1)] {
        assert_eq!(got[i].0.flags & FRAME_FLAG_CORRUPT, 0);
        assert!(got[i].1 == small[k], "frame {i}: pixels differ");
    }
    assert_eq!(got[2].0.sequence, 2);
}

#[test]
fn an_oversized_mcap_frame_is_a_bad_frame_not_the_end_of_replay() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    let small = [picture(40, 30, 0), picture(40, 30, 2)];
    let pictures = [
        (40, 30, small[0].clone()),
        (1920, 1080, picture(1920, 1080, 1)),
        (40, 30, small[1].clone()),
    ];
    write_mcap(&path, &pictures, None);
    let tap = Tap::new("big");
    let (got, out) = replay(&tap, &["--mcap".as_ref(), path.as_os_str()], 3);
    check_oversized(&got, &out, &small);
}

#[test]
fn an_oversized_png_frame_is_a_bad_frame_not_the_end_of_replay() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let small = [picture(40, 30, 0), picture(40, 30, 2)];
    let big = picture(1920, 1080, 1);
    for (k, (w, h, rgb)) in [(40, 30, &small[0]), (1920, 1080, &big), (40, 30, &small[1])]
        .into_iter()
        .enumerate()
    {
        let mut png = Vec::new();
        let mut enc = png::Encoder::new(&mut png, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().unwrap().write_image_data(rgb).unwrap();
        std::fs::write(frames.join(format!("{k:06}.png")), png).unwrap();
    }
    let tap = Tap::new("bigpng");
    let (got, out) = replay(&tap, &["--dir".as_ref(), dir.path().as_os_str()], 3);
    check_oversized(&got, &out, &small);
}

#[test]
fn a_chunk_length_of_2_pow_62_is_damage_reported_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("len.mcap");
    let pictures: Vec<_> = (0..4).map(|k| (40, 30, picture(40, 30, k))).collect();
    write_mcap(&path, &pictures, Some(mcap::Compression::Lz4));
    let mut bytes = std::fs::read(&path).unwrap();
    let chunks = picture_chunks(&bytes);
    assert_eq!(chunks.len(), 4);
    // The third picture's chunk record length: 8 corrupt bytes.
    let at = chunks[2].0;
    bytes[at + 1..at + 9].copy_from_slice(&(1u64 << 62).to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();

    // Bounded by the file's size alone, without a limit: an error, not an allocation.
    let items: Vec<_> = read_mcap_limited(&path, usize::MAX).unwrap().collect();
    assert_eq!(items.iter().filter(|i| i.is_ok()).count(), 2);
    let last = items.last().unwrap().as_ref().unwrap_err();
    assert!(matches!(last, McapSourceError::Damaged { .. }), "{last}");
    assert!(last.to_string().contains("left"), "{last}");

    let rec = McapRecording::load(&path).unwrap();
    assert_eq!(rec.frames.len(), 2, "the frames before the damage");
    let why = rec.damaged.as_deref().unwrap_or("");
    assert!(!why.is_empty(), "damage not reported");
    // The process too: it replays what is readable and ends well.
    let tap = Tap::new("len");
    let (got, out) = replay(&tap, &["--mcap".as_ref(), path.as_os_str()], 2);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "replay: {:?}: {log}", out.status);
    assert_eq!(got.len(), 2, "{log}");
    assert!(log.contains("damaged"), "{log}");
}

#[test]
fn bit_flips_in_a_compressed_chunk_skip_that_chunk_counted() {
    for compression in [mcap::Compression::Lz4, mcap::Compression::Zstd] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flip.mcap");
        let pictures: Vec<_> = (0..5).map(|k| (40, 30, picture(40, 30, k))).collect();
        write_mcap(&path, &pictures, Some(compression));
        let mut bytes = std::fs::read(&path).unwrap();
        let chunks = picture_chunks(&bytes);
        assert_eq!(chunks.len(), 5);
        // Inside picture 2's compressed pixels: its chunk's last quarter.
        let (at, len) = chunks[2];
        let end = at + 9 + len;
        for off in [end - len / 4, end - len / 5] {
            bytes[off] ^= 0x10;
        }
        std::fs::write(&path, &bytes).unwrap();

        let rec = McapRecording::load(&path).unwrap();
        let pass: Vec<_> = rec.pass().unwrap().map(|(_, _, img)| img).collect();
        // Whatever is replayed is what was recorded: frame 2 is gone, not wrong.
        let want: Vec<_> = [0, 1, 3, 4].map(|k| pictures[k].2.clone()).into();
        let got: Vec<_> = pass.iter().map(|i| i.pixels.clone()).collect();
        assert!(
            got == want,
            "{compression:?}: {} frames, pixels differ",
            got.len()
        );
        assert_eq!(rec.damaged_chunks, 1, "{compression:?}");
    }
}
