//! MCAP recordings of compressed images (`foxglove.CompressedImage`, as a driver that
//! passes a USB camera's MJPG through records them): JPEG frames come back as the
//! camera path's decoder gives them, PNG frames byte-equal, in protobuf and JSON; a
//! damaged JPEG, a format replay cannot read and a picture whose header lies are
//! errors that name the message, and the reading goes on past them.

use base64::Engine as _;
use capture::camera::convert::MjpgDecoder;
use capture::foxglove::{timestamp, CompressedImage, COMPRESSED_IMAGE};
use capture::mcap_source::{read_mcap, read_mcap_frames, McapItem};
use mcap::records::MessageHeader;
use prost::Message as _;
use std::collections::BTreeMap;

const W: u32 = 48;
const H: u32 = 32;

/// Frame `k`: a picture with detail in every channel.
fn picture(k: u32) -> Vec<u8> {
    let mut rgb = Vec::with_capacity((W * H * 3) as usize);
    for y in 0..H {
        for x in 0..W {
            rgb.extend_from_slice(&[(x * 5 + k) as u8, (y * 7) as u8, ((x ^ y) * 9 + k) as u8]);
        }
    }
    rgb
}

fn jpeg(rgb: &[u8], quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut out, quality);
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::F_2_2);
    enc.encode(rgb, W as u16, H as u16, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    out
}

fn png(rgb: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, W, H);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().unwrap();
    w.write_image_data(rgb).unwrap();
    w.finish().unwrap();
    out
}

fn protobuf(t_ns: u64, format: &str, data: Vec<u8>) -> Vec<u8> {
    CompressedImage {
        timestamp: Some(timestamp(t_ns)),
        frame_id: "camera".into(),
        data,
        format: format.into(),
    }
    .encode_to_vec()
}

/// Writes the recording: on `/camera/compressed` (protobuf) JPEG 0, PNG 1, a JPEG cut
/// to a third, a webp, JPEG 2 with a ROS-style format string; on `/json/compressed`
/// JPEG 3 in JSON. Returns the time and bytes of the four good ones.
fn write_recording(path: &std::path::Path) -> Vec<(u64, Vec<u8>)> {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let schema = w.add_schema(COMPRESSED_IMAGE, "protobuf", &[]).unwrap();
    let json_schema = w.add_schema(COMPRESSED_IMAGE, "jsonschema", b"{}").unwrap();
    let meta = BTreeMap::new();
    let pb = w
        .add_channel(schema, "/camera/compressed", "protobuf", &meta)
        .unwrap();
    let js = w
        .add_channel(json_schema, "/json/compressed", "json", &meta)
        .unwrap();
    let mut sent = Vec::new();
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, channel, t_ns: u64, data: &[u8]| {
        seq += 1;
        let header = MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: t_ns,
            publish_time: t_ns,
        };
        w.write_to_known_channel(&header, data).unwrap();
    };
    let (j0, p1, j2, j3) = (
        jpeg(&picture(0), 75),
        png(&picture(1)),
        jpeg(&picture(2), 90),
        jpeg(&picture(3), 50),
    );
    put(&mut w, pb, 1_000, &protobuf(1_000, "jpeg", j0.clone()));
    sent.push((1_000, j0.clone()));
    put(&mut w, pb, 2_000, &protobuf(2_000, "png", p1.clone()));
    sent.push((2_000, p1));
    let mut damaged = j0.clone();
    damaged.truncate(damaged.len() / 3);
    put(&mut w, pb, 3_000, &protobuf(3_000, "jpeg", damaged));
    put(&mut w, pb, 4_000, &protobuf(4_000, "webp", vec![1, 2, 3]));
    put(
        &mut w,
        pb,
        5_000,
        &protobuf(5_000, "rgb8; jpeg compressed bgr8", j2.clone()),
    );
    sent.push((5_000, j2));
    let json = serde_json::json!({
        "timestamp": {"sec": 0, "nsec": 6_000},
        "frame_id": "camera",
        "format": "jpeg",
        "data": base64::engine::general_purpose::STANDARD.encode(&j3),
    });
    put(&mut w, js, 6_000, json.to_string().as_bytes());
    sent.push((6_000, j3));
    w.finish().unwrap();
    sent
}

#[test]
fn compressed_frames_replay_as_the_camera_decodes_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("compressed.mcap");
    let sent = write_recording(&path);
    let frames: Vec<_> = read_mcap_frames(&path).unwrap().collect();
    let good: Vec<_> = frames.iter().filter_map(|f| f.as_ref().ok()).collect();
    let bad: Vec<String> = frames
        .iter()
        .filter_map(|f| f.as_ref().err().map(|e| e.to_string()))
        .collect();
    assert_eq!(good.len(), 4, "errors: {bad:?}");
    // The cut JPEG (its header intact, so read) fails at decoding; the webp at reading.
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(
        bad[0].contains("message 3 on /camera/compressed") && bad[0].contains("JPEG"),
        "{bad:?}"
    );
    assert!(bad[1].contains("webp"), "{bad:?}");
    let mut decoder = MjpgDecoder::default();
    for (frame, (t_ns, data)) in good.iter().zip(&sent) {
        assert_eq!(frame.t_ns, *t_ns);
        assert_eq!((frame.width, frame.height), (W, H));
        let want = if *t_ns == 2_000 {
            picture(1)
        } else {
            let mut out = vec![0u8; (W * H * 3) as usize];
            decoder.decode_into(data, W, H, &mut out).unwrap();
            out
        };
        assert!(frame.rgb == want, "frame at {t_ns} ns differs");
    }
    // The messages themselves: the webp refused by name at reading, the damaged JPEG
    // (its header intact) when it is decoded.
    let items: Vec<_> = read_mcap(&path).unwrap().collect();
    let errors: Vec<String> = items
        .iter()
        .filter_map(|i| i.as_ref().err().map(|e| e.to_string()))
        .collect();
    assert!(
        errors
            .iter()
            .any(|e| e.contains("webp") && e.contains("/camera/compressed")),
        "{errors:?}"
    );
    let damaged = items.iter().find_map(|i| match i {
        Ok(McapItem::Image(img)) if img.t_ns == 3_000 => Some(img.clone()),
        _ => None,
    });
    let damaged = damaged.expect("the damaged JPEG's header still reads");
    assert_eq!(damaged.encoding, "jpeg");
    assert!(damaged.to_rgb().is_err());
}
