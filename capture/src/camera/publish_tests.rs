//! The frame sink against a real (in-process) frame service: what a subscriber gets.

use super::*;
use shm_config::config::ServiceLimits;
use shm_config::names::Prefix;
use shm_config::LeftoverGuard;

/// A test's bus and the guard that removes its files when the test ends (bind the
/// guard first: it then drops after everything made from the bus).
fn bus(tag: &str) -> (LeftoverGuard, Bus) {
    let prefix = Prefix::new(&format!("tcam{tag}{}", std::process::id())).unwrap();
    let limits = ServiceLimits {
        max_frame_bytes: 64 * 48 * 3,
        ..Default::default()
    };
    let bus = Bus::new(&prefix, &limits, &format!("camtest{tag}")).unwrap();
    (LeftoverGuard(prefix), bus)
}

#[test]
fn yuyv_buffers_arrive_as_rgb_frames_with_their_stamps() {
    let (_cleanup, bus) = bus("y");
    let service = bus.frames().unwrap();
    let sub = bus.frame_subscriber(&service).unwrap();
    let mut sink = FrameSink::new(&bus, CameraFormat::Yuyv, 4, 2, 12, YuvRange::Limited).unwrap();

    // Row 0: black, black; row 1: white, white (BT.601 limited), padded rows of 12 bytes.
    let yuyv = [
        16, 128, 16, 128, 16, 128, 16, 128, 0, 0, 0, 0, //
        235, 128, 235, 128, 235, 128, 235, 128, 1, 1, 1, 1,
    ];
    let before = monotonic_ns();
    for (i, seq) in [7u32, 8, 11].into_iter().enumerate() {
        sink.publish(&CameraBuffer {
            data: &yuyv,
            capture_ns: 1_000 + i as u64,
            driver_sequence: seq,
            driver_error: false,
        })
        .unwrap();
    }
    assert_eq!(sink.stats.published, 3);
    assert_eq!(sink.stats.driver_dropped, 2); // 9 and 10 never came
    let mut got = Vec::new();
    while let Some(s) = sub.receive().unwrap() {
        got.push((*s.user_header(), s.payload().to_vec()));
    }
    assert_eq!(got.len(), 3);
    for (i, (h, px)) in got.iter().enumerate() {
        assert_eq!(h.sequence, i as u64);
        assert_eq!(h.capture_ns, 1_000 + i as u64);
        assert!(h.publish_ns >= before);
        assert_eq!((h.width, h.height, h.stride), (4, 2, 12));
        assert_eq!(h.pixel_format(), Some(PixelFormat::Rgb8));
        assert!(!h.is_corrupt());
        assert_eq!(h.expected_len(), Some(px.len()));
        assert!(px[..12].iter().all(|&v| v == 0), "{px:?}");
        assert!(px[12..].iter().all(|&v| v == 255), "{px:?}");
    }
}

#[test]
fn undecodable_buffers_go_out_flagged_corrupt_and_empty() {
    let (_cleanup, bus) = bus("m");
    let service = bus.frames().unwrap();
    let sub = bus.frame_subscriber(&service).unwrap();
    let mut sink = FrameSink::new(&bus, CameraFormat::Mjpg, 64, 48, 0, YuvRange::Full).unwrap();
    for (data, driver_error) in [
        (&b"\xff\xd8garbage"[..], false),
        (&[][..], false),
        (&b"x"[..], true),
    ] {
        sink.publish(&CameraBuffer {
            data,
            capture_ns: 5,
            driver_sequence: 0,
            driver_error,
        })
        .unwrap();
    }
    assert_eq!(sink.stats.corrupt, 3);
    assert_eq!(sink.stats.published, 0);
    let mut n = 0;
    while let Some(s) = sub.receive().unwrap() {
        assert!(s.user_header().is_corrupt());
        assert!(s.payload().is_empty());
        assert_eq!(s.user_header().sequence, n);
        n += 1;
    }
    assert_eq!(n, 3);
}

#[test]
fn frames_larger_than_the_service_allows_are_refused_up_front() {
    let (_cleanup, bus) = bus("l");
    let e = FrameSink::new(&bus, CameraFormat::Yuyv, 640, 480, 0, YuvRange::Limited)
        .err()
        .unwrap();
    assert!(e.to_string().contains("max_frame_bytes"), "{e}");
}
