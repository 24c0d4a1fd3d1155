//! The services round-trip a frame and a pose zero-copy, every file of a set carries
//! its prefix, and nothing is left behind once the ports are dropped.

use shm_config::bus::{leftover_files, Bus};
use shm_config::{FrameHeader, PixelFormat, PoseMsg, Prefix, ServiceLimits};

fn unique_prefix(tag: &str) -> Prefix {
    shm_config::testing::unique_prefix("t", tag)
}

#[test]
fn frame_and_pose_round_trip_and_files_carry_the_prefix() {
    let prefix = unique_prefix("rt");
    let limits = ServiceLimits {
        max_frame_bytes: 64 * 48 * 3,
        ..Default::default()
    };
    {
        let bus = Bus::new(&prefix, &limits, "test").unwrap();
        let frames = bus.frames().unwrap();
        let publisher = bus.frame_publisher(&frames).unwrap();
        let subscriber = bus.frame_subscriber(&frames).unwrap();
        let event = bus.event(&bus.names().frames_event).unwrap();
        let notifier = bus.notifier(&event).unwrap();
        let listener = bus.listener(&event).unwrap();

        let mut sample = publisher.loan_slice_uninit(64 * 48 * 3).unwrap();
        *sample.user_header_mut() = FrameHeader {
            sequence: 7,
            width: 64,
            height: 48,
            stride: 192,
            pixel_format: PixelFormat::Rgb8 as u32,
            ..Default::default()
        };
        let sample = sample.write_from_fn(|i| (i % 251) as u8);
        sample.send().unwrap();
        notifier.notify().unwrap();

        let mut woke = 0;
        listener
            .timed_wait(|_| woke += 1, std::time::Duration::from_secs(5))
            .unwrap();
        assert_eq!(woke, 1);
        let got = subscriber.receive().unwrap().expect("frame");
        assert_eq!(got.user_header().sequence, 7);
        assert_eq!(got.user_header().expected_len(), Some(got.payload().len()));
        assert!(got
            .payload()
            .iter()
            .enumerate()
            .all(|(i, &b)| b == (i % 251) as u8));

        // A frame larger than the limit is refused, not truncated.
        assert!(publisher.loan_slice_uninit(64 * 48 * 3 + 1).is_err());

        let poses = bus.poses().unwrap();
        let pp = poses.publisher_builder().create().unwrap();
        let ps = poses.subscriber_builder().create().unwrap();
        pp.send_copy(PoseMsg {
            frame_sequence: 7,
            valid: 1,
            position: [0.1, 0.2, 0.6],
            ..Default::default()
        })
        .unwrap();
        let p = ps.receive().unwrap().expect("pose");
        assert_eq!(p.frame_sequence, 7);
        assert_eq!(p.position, [0.1, 0.2, 0.6]);

        let files = leftover_files(&prefix);
        assert!(!files.is_empty(), "no file carries the prefix");
        drop(got);
        drop(p);
    }
    // Dropping every port and node removes all of the set's resources except
    // iceoryx2's persistent per-domain node counter, which the launcher removes
    // once the whole set has exited.
    let left = leftover_files(&prefix);
    assert!(
        left.iter()
            .all(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "left behind: {left:?}"
    );
    shm_config::bus::remove_leftover_files(&prefix);
    assert_eq!(leftover_files(&prefix), Vec::<std::path::PathBuf>::new());
}

#[test]
fn two_prefixes_do_not_see_each_other() {
    let a = unique_prefix("a");
    let b = unique_prefix("b");
    let limits = ServiceLimits::default();
    let bus_a = Bus::new(&a, &limits, "a").unwrap();
    let bus_b = Bus::new(&b, &limits, "b").unwrap();
    let pa = bus_a.poses().unwrap();
    let pb = bus_b.poses().unwrap();
    let publisher = pa.publisher_builder().create().unwrap();
    let sub_b = pb.subscriber_builder().create().unwrap();
    publisher.send_copy(PoseMsg::default()).unwrap();
    assert!(sub_b.receive().unwrap().is_none());
    drop((publisher, sub_b, pa, pb, bus_a, bus_b));
    shm_config::bus::remove_leftover_files(&a);
    shm_config::bus::remove_leftover_files(&b);
}
