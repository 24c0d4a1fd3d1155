//! MCAP recordings through the `replay` binary over shared memory: the frames that
//! `Recorder` wrote arrive byte-equal, in order, paced and looped as asked, each with
//! its recorded reference; malformed messages are skipped and counted, and a missing
//! file is a setup error.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use capture::record::{Compression, Recorder};
use capture::replay::mcap::McapRecording;
use mcap::records::MessageHeader;
use shm_config::messages::FRAME_FLAG_LOOPED;
use shm_config::{FrameHeader, LeftoverGuard, PixelFormat, ReferencePose};

const W: u32 = 40;
const H: u32 = 30;
const PERIOD_NS: u64 = 20_000_000;

/// Frame `k`: a 40x30 picture that differs in every pixel and frame, recorded with a
/// padded stride; returns the header, the padded payload and the packed RGB8.
fn frame(k: u64) -> (FrameHeader, Vec<u8>, Vec<u8>) {
    let stride = W as usize * 3 + 7;
    let mut payload = vec![0xAB; stride * H as usize];
    let mut packed = Vec::new();
    for y in 0..H as usize {
        for x in 0..W as usize {
            let px = [
                (x * 5 + k as usize) as u8,
                (y * 7) as u8,
                (k * 31 + (x ^ y) as u64) as u8,
            ];
            payload[y * stride + 3 * x..][..3].copy_from_slice(&px);
            packed.extend_from_slice(&px);
        }
    }
    let t = 5_000_000_000 + k * PERIOD_NS;
    let header = FrameHeader {
        sequence: k,
        capture_ns: t,
        publish_ns: t + 100_000,
        width: W,
        height: H,
        stride: stride as u32,
        pixel_format: PixelFormat::Rgb8 as u32,
        ..Default::default()
    };
    (header, payload, packed)
}

fn reference(k: u64) -> ReferencePose {
    let a = 0.01 * k as f64;
    ReferencePose {
        t_ns: 5_000_000_000 + k * PERIOD_NS,
        position: [0.1 + a, 0.14, 0.9 - a],
        quaternion_wxyz: [a.cos(), a.sin(), 0.0, 0.0],
        source: 4,
        ..Default::default()
    }
}

/// A recording of `n` frames with a reference each, as `record` writes it.
fn write_recording(path: &Path, n: u64) -> Vec<Vec<u8>> {
    let mut rec = Recorder::new(Cursor::new(Vec::new()), Compression::Lz4, 0).unwrap();
    let mut packed = Vec::new();
    for k in 0..n {
        let (h, payload, p) = frame(k);
        assert!(rec.write_frame(&h, &payload, h.publish_ns + 5).unwrap());
        rec.write_reference(&reference(k), h.publish_ns + 6)
            .unwrap();
        packed.push(p);
    }
    let (_, out) = rec.finish().unwrap();
    std::fs::write(path, out.into_inner()).unwrap();
    packed
}

mod bus_tap;
use bus_tap::{fresh_prefix, Tap};

#[test]
fn mcap_frames_arrive_byte_equal_in_order_with_their_references() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let packed = write_recording(&path, 6);
    let tap = Tap::new("mc");
    let prefix = tap.prefix.clone();
    // Two passes and a half: the loop starts again at the first frame, flagged.
    let replay = Command::new(env!("CARGO_BIN_EXE_replay"))
        .arg("--mcap")
        .arg(&path)
        .args(["--prefix", prefix.as_str(), "--loop", "--max-frames", "9"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (got, mut references) = tap.collect(9, Duration::from_secs(30));
    let out = replay.wait_with_output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "replay failed: {log}");
    tap.drain_references(&mut references);
    assert_eq!(got.len(), 9, "{log}");
    for (i, (h, data)) in got.iter().enumerate() {
        let k = i % 6;
        assert_eq!(h.sequence, i as u64);
        assert_eq!(h.source_index, k as u64);
        assert_eq!(h.source_t_ns, 5_000_000_000 + k as u64 * PERIOD_NS);
        assert_eq!((h.width, h.height, h.stride), (W, H, W * 3));
        assert_eq!(h.pixel_format, PixelFormat::Rgb8 as u32);
        assert_eq!(
            h.flags & FRAME_FLAG_LOOPED != 0,
            i == 6,
            "frame {i} flags {}",
            h.flags
        );
        assert!(
            data == &packed[k],
            "frame {i}: pixels differ from recorded frame {k}"
        );
        if i > 0 {
            // Paced at the recorded 20 ms (no wall-clock bound: only the order).
            assert!(h.capture_ns > got[i - 1].0.capture_ns);
        }
        // Its truth went out at its capture time, as recorded.
        let r = references
            .iter()
            .find(|r| r.t_ns == h.capture_ns)
            .unwrap_or_else(|| panic!("frame {i}: no reference at its capture time"));
        let want = reference(k as u64);
        for (a, b) in r
            .position
            .iter()
            .chain(&r.quaternion_wxyz)
            .zip(want.position.iter().chain(&want.quaternion_wxyz))
        {
            assert!(
                (a - b).abs() < 1e-12,
                "frame {i}: reference {r:?}, recorded {want:?}"
            );
        }
    }
    assert_eq!(references.len(), 9);
}

#[test]
fn malformed_messages_are_skipped_and_counted_and_a_missing_file_is_a_setup_error() {
    use capture::foxglove::{
        encode_raw_image, raw_image_descriptor_set, RawImage, POSE_IN_FRAME, RAW_IMAGE,
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("odd.mcap");
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let img_schema = w
        .add_schema(RAW_IMAGE, "protobuf", &raw_image_descriptor_set())
        .unwrap();
    let pose_schema = w.add_schema(POSE_IN_FRAME, "jsonschema", b"{}").unwrap();
    let img = w
        .add_channel(img_schema, "/camera/image", "protobuf", &BTreeMap::new())
        .unwrap();
    let refs = w
        .add_channel(pose_schema, "/reference", "json", &BTreeMap::new())
        .unwrap();
    let header = |channel_id, t| MessageHeader {
        channel_id,
        sequence: 0,
        log_time: t,
        publish_time: t,
    };
    let image = |t: u64, encoding: &str, data: &[u8]| {
        let h = RawImage {
            timestamp: Some(capture::foxglove::timestamp(t)),
            frame_id: "camera".into(),
            width: 2,
            height: 1,
            encoding: encoding.into(),
            step: 6,
            data: Vec::new(),
        };
        let mut buf = Vec::new();
        encode_raw_image(&h, data, &mut buf);
        buf
    };
    let good = image(1_000, "rgb8", &[1, 2, 3, 4, 5, 6]);
    w.write_to_known_channel(&header(img, 1_000), &good)
        .unwrap();
    // Not protobuf; an encoding replay does not convert; pixels shorter than the geometry.
    w.write_to_known_channel(&header(img, 2_000), b"\xff\xff\xff garbage")
        .unwrap();
    w.write_to_known_channel(&header(img, 3_000), &image(3_000, "yuv422", &[0; 6]))
        .unwrap();
    w.write_to_known_channel(&header(img, 4_000), &image(4_000, "rgb8", &[0; 4]))
        .unwrap();
    w.write_to_known_channel(
        &header(img, 5_000),
        &image(50_000_000, "bgr8", &[9, 8, 7, 6, 5, 4]),
    )
    .unwrap();
    // A broken pose and a quaternion of zero length.
    w.write_to_known_channel(&header(refs, 1_000), b"{\"timestamp\":")
        .unwrap();
    let zero = r#"{"timestamp":{"sec":0,"nsec":1000},"frame_id":"target","pose":{"position":{"x":0,"y":0,"z":1},"orientation":{"x":0,"y":0,"z":0,"w":0}}}"#;
    w.write_to_known_channel(&header(refs, 1_000), zero.as_bytes())
        .unwrap();
    w.finish().unwrap();
    std::fs::write(&path, w.into_inner().into_inner()).unwrap();

    let rec = McapRecording::load(&path).unwrap();
    assert_eq!(rec.frames.len(), 2, "two good frames");
    assert_eq!(rec.skipped, 5, "three bad images and two bad poses");
    assert_eq!(rec.references, 0);
    assert!(rec.damaged.is_none());
    assert_eq!(rec.frames[1].t_ns, 50_000_000);
    let frames: Vec<_> = rec.pass().unwrap().map(|(_, _, img)| img).collect();
    let mut rgb = [0u8; 6];
    frames[1].write_rgb(&mut rgb).unwrap();
    assert_eq!(rgb, [7, 8, 9, 4, 5, 6], "bgr8 converted to rgb8");

    // A file that does not exist: exit code 2 (the launcher does not restart it).
    let miss = fresh_prefix("miss");
    let _guard = LeftoverGuard(miss.clone());
    let out = Command::new(env!("CARGO_BIN_EXE_replay"))
        .arg("--mcap")
        .arg(dir.path().join("missing.mcap"))
        .args(["--prefix", miss.as_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.mcap"));
}
