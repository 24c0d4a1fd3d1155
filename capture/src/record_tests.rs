//! Recording round trips: what `Recorder` writes, `read_mcap_frames` and an independent
//! MCAP reader (mcap's MessageStream) read back; `record_live` on a bus of its own with
//! and without a controller publishing commands.

use super::*;
use crate::foxglove::PoseInFrame;
use crate::mcap_source::{read_mcap_frames, to_packed_rgb, McapSourceError};
use crate::record_command::{CommandJson, COMMAND_SCHEMA_NAME};
use shm_config::messages::CMD_STATE_VALID;
use shm_config::messages::FRAME_FLAG_CORRUPT;
use std::io::Cursor;

/// An 8x4 RGB frame padded to a 30-byte stride, pixel values a function of (k, x, y).
fn frame(k: u64) -> (FrameHeader, Vec<u8>, Vec<u8>) {
    let (w, h, stride) = (8u32, 4u32, 30usize);
    let mut payload = vec![0xEE; stride * h as usize];
    let mut packed = Vec::new();
    for y in 0..h as usize {
        for x in 0..w as usize {
            let px = [(k * 40 + x as u64) as u8, (y * 50) as u8, (x * y) as u8];
            payload[y * stride + 3 * x..y * stride + 3 * x + 3].copy_from_slice(&px);
            packed.extend_from_slice(&px);
        }
    }
    let header = FrameHeader {
        sequence: k,
        capture_ns: 1_000_000_000 + k * 50_000_000,
        publish_ns: 1_000_000_000 + k * 50_000_000 + 300_000,
        width: w,
        height: h,
        stride: stride as u32,
        pixel_format: PixelFormat::Rgb8 as u32,
        ..Default::default()
    };
    (header, payload, packed)
}

fn pose(seq: u64, valid: bool) -> PoseMsg {
    PoseMsg {
        frame_sequence: seq,
        capture_ns: 1_000_000_000 + seq * 50_000_000,
        publish_ns: 1_000_000_000 + seq * 50_000_000 + 2_000_000,
        position: [0.1 * seq as f64, -0.2, 0.6],
        quaternion_wxyz: [0.9950041652780258, 0.09983341664682815, 0.0, 0.0],
        valid: valid as u8,
        ..Default::default()
    }
}

fn command(seq: u64) -> ControlCommand {
    ControlCommand {
        sequence: seq,
        t_ns: 1_054_000_000 + seq * 20_000_000,
        pose_sequence: 1,
        pose_capture_ns: 1_050_000_000 + seq * 20_000_000,
        publish_ns: 1_054_100_000 + seq * 20_000_000,
        position_setpoint: [0.1575, 0.0597, 0.5 + 0.01 * seq as f64],
        velocity_setpoint: [0.0, 0.3, -0.05],
        attitude_wxyz: [0.9, 0.1, 0.0, 0.0],
        yaw_setpoint: 0.02,
        thrust: 19.5,
        mode: shm_config::ControlMode::Descend as u32,
        flags: CMD_STATE_VALID,
    }
}

fn record(compression: Compression) -> (tempfile::TempDir, std::path::PathBuf, Vec<Vec<u8>>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let mut rec = Recorder::new(Cursor::new(Vec::new()), compression, 0).unwrap();
    let mut expected = Vec::new();
    for k in 0..3 {
        let (h, payload, packed) = frame(k);
        assert!(rec.write_frame(&h, &payload, h.publish_ns + 1).unwrap());
        expected.push(packed);
    }
    // A corrupt frame and one whose payload is shorter than its geometry: skipped.
    let (mut h, payload, _) = frame(3);
    h.flags = FRAME_FLAG_CORRUPT;
    assert!(!rec.write_frame(&h, &[], 0).unwrap());
    let (h, _, _) = frame(4);
    assert!(!rec.write_frame(&h, &payload[..10], 0).unwrap());
    rec.write_pose(&pose(1, true), 5).unwrap();
    rec.write_pose(&pose(2, false), 6).unwrap();
    let r = ReferencePose {
        t_ns: 1_050_000_000,
        position: [0.1, -0.2, 0.61],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    rec.write_reference(&r, 7).unwrap();
    rec.write_command(&command(1), 8).unwrap();
    let (stats, out) = rec.finish().unwrap();
    assert_eq!(
        stats,
        RecordStats {
            frames: 3,
            frames_skipped: 2,
            poses: 2,
            valid_poses: 1,
            references: 1,
            commands: 1,
        }
    );
    std::fs::write(&path, out.into_inner()).unwrap();
    (dir, path, expected)
}

#[test]
fn frames_come_back_packed_with_their_capture_times_for_every_compression() {
    for c in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let (_dir, path, expected) = record(c);
        let frames: Vec<_> = read_mcap_frames(&path)
            .unwrap()
            .map(|f| f.unwrap())
            .collect();
        assert_eq!(frames.len(), 3, "{c:?}");
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(f.t_ns, 1_000_000_000 + k as u64 * 50_000_000);
            assert_eq!((f.width, f.height), (8, 4));
            assert_eq!(f.rgb, expected[k], "{c:?} frame {k}");
        }
    }
}

#[test]
fn an_independent_reader_sees_foxglove_schemas_and_poses() {
    let (_dir, path, _) = record(Compression::Lz4);
    let bytes = std::fs::read(&path).unwrap();
    let mut topics: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        match m.channel.topic.as_str() {
            "/camera/image" => {
                assert_eq!(
                    (schema.name.as_str(), schema.encoding.as_str()),
                    (RAW_IMAGE, "protobuf")
                );
                assert_eq!(m.channel.message_encoding, "protobuf");
            }
            "/pose" | "/reference" => {
                assert_eq!(
                    (schema.name.as_str(), schema.encoding.as_str()),
                    (POSE_IN_FRAME, "jsonschema")
                );
                assert_eq!(m.channel.message_encoding, "json");
            }
            "/command" => {
                assert_eq!(
                    (schema.name.as_str(), schema.encoding.as_str()),
                    (COMMAND_SCHEMA_NAME, "jsonschema")
                );
                let _: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
                assert_eq!((m.log_time, m.publish_time), (8, command(1).publish_ns));
            }
            _ => {}
        }
        topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push(m.data.to_vec());
    }
    assert_eq!(topics["/camera/image"].len(), 3);
    assert_eq!(topics["/pose/stats"].len(), 2);
    assert_eq!(
        topics["/pose"].len(),
        1,
        "only the valid pose is a PoseInFrame"
    );
    let p: PoseInFrame = serde_json::from_slice(&topics["/pose"][0]).unwrap();
    assert_eq!(p.timestamp.ns(), 1_050_000_000);
    assert_eq!(p.frame_id, "target");
    assert!((p.pose.position.x - 0.1).abs() < 1e-12);
    // (w, x, y, z) = (cos 0.1, sin 0.1, 0, 0): 0.2 rad roll, w and x in Foxglove's slots.
    assert!((p.pose.orientation.w - 0.1f64.cos()).abs() < 1e-12);
    assert!((p.pose.orientation.x - 0.1f64.sin()).abs() < 1e-12);
    let r: PoseInFrame = serde_json::from_slice(&topics["/reference"][0]).unwrap();
    assert!((r.pose.position.z - 0.61).abs() < 1e-12);
    let stats: serde_json::Value = serde_json::from_slice(&topics["/pose/stats"][1]).unwrap();
    assert_eq!(stats["valid"], false);
    assert!((stats["capture_to_pose_ms"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    assert_eq!(topics["/command"].len(), 1);
    let c: CommandJson = serde_json::from_slice(&topics["/command"][0]).unwrap();
    assert_eq!(c, CommandJson::of(&command(1)));
    assert_eq!(c.mode, "descend");
    assert!(c.valid);
    assert_eq!(c.pose_capture_ns, 1_070_000_000);
    assert!((c.capture_to_command_ms - 4.0).abs() < 1e-9);
    assert_eq!((c.attitude.w, c.attitude.x), (0.9, 0.1));
    assert_eq!(c.thrust_n, 19.5);
}

#[test]
fn bad_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.mcap");
    assert!(matches!(
        read_mcap_frames(&missing),
        Err(McapSourceError::Open { .. })
    ));
    let text = dir.path().join("text.mcap");
    std::fs::write(&text, "hello, not an mcap file").unwrap();
    assert!(matches!(
        read_mcap_frames(&text),
        Err(McapSourceError::Mcap { .. })
    ));

    // A recording cut in the middle (the recorder was killed): the frames before the
    // cut may come out, then an error ends the iteration; nothing panics.
    let (_d, path, expected) = record(Compression::None);
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let items: Vec<_> = read_mcap_frames(&cut).unwrap().collect();
    assert!(items.last().is_some_and(|r| r.is_err()));
    for (k, item) in items.iter().enumerate() {
        if let Ok(f) = item {
            assert_eq!(f.rgb, expected[k]);
        }
    }
}

#[test]
fn json_images_of_other_tools_and_other_encodings_are_read() {
    use base64::Engine as _;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("json.mcap");
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema(RAW_IMAGE, "jsonschema", b"{}").unwrap();
    let ch = w
        .add_channel(schema, "/img", "json", &BTreeMap::new())
        .unwrap();
    // 2x1 bgr8: blue then red.
    let data = base64::engine::general_purpose::STANDARD.encode([255u8, 0, 0, 0, 0, 255]);
    let msg = format!(
        r#"{{"timestamp":{{"sec":3,"nsec":5}},"frame_id":"c","width":2,"height":1,"encoding":"bgr8","step":6,"data":"{data}"}}"#
    );
    let header = MessageHeader {
        channel_id: ch,
        sequence: 1,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, msg.as_bytes()).unwrap();
    w.write_to_known_channel(&header, b"{broken").unwrap();
    w.finish().unwrap();
    std::fs::write(&path, w.into_inner().into_inner()).unwrap();
    let items: Vec<_> = read_mcap_frames(&path).unwrap().collect();
    assert_eq!(items.len(), 2);
    let f = items[0].as_ref().unwrap();
    assert_eq!(f.t_ns, 3_000_000_005);
    assert_eq!(f.rgb, [0, 0, 255, 255, 0, 0]);
    assert!(matches!(items[1], Err(McapSourceError::BadImage { .. })));

    assert_eq!(
        to_packed_rgb(&[7, 9, 0], 2, 1, 3, "mono8").unwrap(),
        [7, 7, 7, 9, 9, 9]
    );
    assert!(to_packed_rgb(&[0; 6], 2, 1, 6, "rgba8").is_err());
    assert!(to_packed_rgb(&[0; 5], 2, 1, 6, "rgb8").is_err());
    assert!(to_packed_rgb(&[0; 6], 2, 1, 2, "rgb8").is_err());
}

/// `record_live` on a bus of its own for 1.5 s; when `sent` is not empty, a
/// controller's outlet sends it once the recorder has subscribed, and stays up until
/// the recording ends (a dropped publisher takes its undelivered samples with it).
/// The file's /command messages.
fn record_live_commands(tag: &str, sent: &[ControlCommand]) -> Vec<CommandJson> {
    use iceoryx2::service::port_factory::PortFactory as _;
    let prefix = shm_config::testing::unique_prefix("rec", tag);
    let _guard = shm_config::LeftoverGuard(prefix.clone());
    let scratch = shm_config::testing::Scratch::new("record", tag);
    let path = scratch.0.join("live.mcap");
    let limits = shm_config::config::ServiceLimits::default();
    let bus = shm_config::Bus::new(&prefix, &limits, "test-controller").unwrap();
    let controls = bus.controls().unwrap();
    let recorder = {
        let (prefix, path, limits) = (prefix.clone(), path.clone(), limits.clone());
        std::thread::spawn(move || {
            let bus = shm_config::Bus::new(&prefix, &limits, "test-record").unwrap();
            let for_ = Some(std::time::Duration::from_millis(1500));
            record_live(&bus, &path, Compression::None, for_)
        })
    };
    let _outlet = (!sent.is_empty()).then(|| {
        let mut out: shm_config::Outlet<ControlCommand> =
            shm_config::Outlet::new(&bus, &controls, &bus.names().control_event).unwrap();
        // Publish only once the recorder's subscriber exists (no sleep-and-hope).
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        while controls.dynamic_config().number_of_subscribers() == 0 {
            assert!(std::time::Instant::now() < deadline, "never subscribed");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        for c in sent {
            assert!(out.send(*c));
        }
        out
    });
    let (stats, _missed) = recorder.join().unwrap().expect("recorded");
    let bytes = std::fs::read(&path).unwrap();
    let commands: Vec<CommandJson> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/command")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert_eq!(stats.commands as usize, commands.len());
    commands
}

#[test]
fn record_live_writes_every_command_of_the_controller() {
    let sent: Vec<ControlCommand> = (1..=6)
        .map(|k| ControlCommand {
            flags: if k == 3 { 0 } else { CMD_STATE_VALID },
            ..command(k)
        })
        .collect();
    let commands = record_live_commands("cmd", &sent);
    assert_eq!(commands.len(), 6, "every command recorded");
    for (c, want) in commands.iter().zip(&sent) {
        assert_eq!(*c, CommandJson::of(want));
    }
    assert!(!commands[2].valid && commands[3].valid);
}

#[test]
fn without_a_controller_the_command_topic_stays_empty() {
    assert!(record_live_commands("none", &[]).is_empty());
}

/// The messages per chunk of a finished recording, in file order (the first chunk,
/// schemas and channels only, left out).
fn messages_per_chunk(bytes: &[u8]) -> Vec<usize> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let counts: Vec<usize> = summary
        .chunk_indexes
        .iter()
        .map(|c| summary.stream_chunk(bytes, c).unwrap().count())
        .collect();
    assert_eq!(
        counts[0], 0,
        "the schemas and channels are a chunk of their own"
    );
    counts[1..].to_vec()
}

#[test]
fn chunks_close_at_the_policys_size_or_age_so_a_kill_loses_little() {
    // By size: 3 frames of 8x4 (120 bytes of strided pixels, ~185 a record) in
    // 600 bytes; a chunk closes before a message that would not fit.
    let policy = ChunkPolicy {
        max_bytes: 600,
        max_age_ns: u64::MAX,
    };
    let mut rec =
        Recorder::with_chunks(Cursor::new(Vec::new()), Compression::None, 0, policy).unwrap();
    for k in 0..10 {
        let (h, payload, _) = frame(k);
        rec.write_frame(&h, &payload, h.publish_ns).unwrap();
    }
    let (_, out) = rec.finish().unwrap();
    assert_eq!(messages_per_chunk(out.get_ref()), [3, 3, 3, 1]);

    // By age: poses (stats only) 0.3 s apart close a chunk once it is 1 s old.
    let policy = ChunkPolicy {
        max_bytes: u64::MAX,
        max_age_ns: 1_000_000_000,
    };
    let mut rec =
        Recorder::with_chunks(Cursor::new(Vec::new()), Compression::Lz4, 0, policy).unwrap();
    for k in 0..12 {
        rec.write_pose(&pose(k, false), k * 300_000_000).unwrap();
    }
    // An idle chunk: closed by the tick once it is old enough, not before.
    rec.close_stale_chunk(12 * 300_000_000).unwrap();
    let (_, out) = rec.finish().unwrap();
    assert_eq!(messages_per_chunk(out.get_ref()), [5, 5, 2]);

    let mut rec =
        Recorder::with_chunks(Cursor::new(Vec::new()), Compression::Lz4, 0, policy).unwrap();
    rec.write_pose(&pose(1, false), 0).unwrap();
    rec.close_stale_chunk(999_999_999).unwrap();
    rec.write_pose(&pose(2, false), 999_999_999).unwrap();
    rec.close_stale_chunk(1_000_000_000).unwrap();
    rec.write_pose(&pose(3, false), 1_000_000_001).unwrap();
    let (_, out) = rec.finish().unwrap();
    assert_eq!(messages_per_chunk(out.get_ref()), [2, 1]);
}

/// A file that outlives its writer (shared), to see what reached it so far.
#[derive(Clone, Default)]
struct Shared(std::rc::Rc<std::cell::RefCell<Cursor<Vec<u8>>>>);

impl std::io::Write for Shared {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl std::io::Seek for Shared {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(pos)
    }
}

#[test]
fn every_closed_chunk_is_in_the_file_before_the_next_message() {
    // What reached the file after each write is what a kill would leave: each
    // closed chunk (and its index) is flushed through the 1 MiB BufWriter.
    let file = Shared::default();
    let policy = ChunkPolicy {
        max_bytes: 600,
        max_age_ns: u64::MAX,
    };
    let out = std::io::BufWriter::with_capacity(1 << 20, file.clone());
    let mut rec = Recorder::with_chunks(out, Compression::Lz4, 0, policy).unwrap();
    let in_file = || file.0.borrow().get_ref().len();
    let start = in_file();
    let mut sizes = Vec::new();
    for k in 0..6 {
        let (h, payload, _) = frame(k);
        rec.write_frame(&h, &payload, h.publish_ns).unwrap();
        sizes.push(in_file());
    }
    // The file's start (header, schemas, channels, metadata) was flushed by
    // `with_chunks`. Of an open chunk only its placeholder header is in the file
    // (mcap's writer seeks, and a seek flushes the BufWriter); frames 0-2 reach
    // it whole, closed, when frame 3 does not fit in their chunk.
    assert!(start > 0);
    let open_header = sizes[0] - start;
    assert!(open_header > 0 && open_header < 64, "{open_header}");
    assert_eq!(sizes[..3], [sizes[0]; 3]);
    assert!(sizes[3] > sizes[2] + 3 * 150);
    assert_eq!(sizes[3..], [sizes[3]; 3]);
    let (_, out) = rec.finish().unwrap();
    drop(out);
    assert_eq!(messages_per_chunk(file.0.borrow().get_ref()), [3, 3]);
}
