//! Random and mutated input never panics the link, and the counters account for it.

mod common;

use common::from_autopilot;
use mavlink_link::mavlink::dialects::common::{
    MavMessage, ATTITUDE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
};
use mavlink_link::{Estimate, Link, LinkConfig, Profile, Setpoint};
use proptest::prelude::*;

fn valid_frames() -> Vec<u8> {
    let msgs = [
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA::default()),
        MavMessage::ATTITUDE(ATTITUDE_DATA::default()),
    ];
    msgs.iter()
        .enumerate()
        .flat_map(|(i, m)| from_autopilot(m, i as u8))
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), now in any::<u64>()) {
        let mut link = Link::new(LinkConfig::default()).unwrap();
        link.receive(&bytes, now);
        link.receive_stream(&bytes, now);
        let mut out = Vec::new();
        link.poll(now, &mut out);
    }

    #[test]
    fn mutated_frames_never_panic_and_clean_frames_still_decode(
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8),
        cut in any::<usize>(),
        chunk in 1usize..64,
    ) {
        let clean = valid_frames();
        let mut bytes = clean.clone();
        for (at, x) in &flips {
            let i = at % bytes.len();
            bytes[i] ^= x;
        }
        bytes.truncate(cut % (bytes.len() + 1));
        let mut link = Link::new(LinkConfig::default()).unwrap();
        link.receive(&bytes, 1);
        for piece in bytes.chunks(chunk) {
            link.receive_stream(piece, 2);
        }
        // After any garbage, a clean datagram decodes completely.
        prop_assert_eq!(link.receive(&clean, 3), 3);
    }

    #[test]
    fn absurd_estimates_and_times_never_panic(
        p in proptest::array::uniform3(proptest::num::f64::ANY),
        q in proptest::array::uniform4(proptest::num::f64::ANY),
        s in proptest::array::uniform6(proptest::num::f64::ANY),
        t in any::<u64>(), now in any::<u64>(),
    ) {
        for profile in [Profile::Px4, Profile::ArduPilot] {
            let mut link = Link::new(LinkConfig { profile, ..LinkConfig::default() }).unwrap();
            if let Ok(e) = Estimate::new(t, p, q, s) {
                link.on_estimate(&e);
            }
            if let Ok(sp) = Setpoint::new(t, p) {
                link.on_setpoint(&sp);
            }
            let mut out = Vec::new();
            link.poll(now, &mut out);
            link.poll(now.wrapping_add(1 << 40), &mut out);
            let _ = link.status(now);
        }
    }
}

#[test]
fn counts_reasons_separately() {
    let mut link = Link::new(LinkConfig::default()).unwrap();
    let frame = from_autopilot(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()), 0);
    let mut bad = frame.clone();
    bad[11] ^= 1;
    link.receive(&[1, 2, 3], 0);
    link.receive(&bad, 0);
    link.receive(&frame[..frame.len() - 1], 0);
    let c = link.status(0).parse;
    assert_eq!(
        (c.garbage_bytes >= 3, c.bad_crc >= 1, c.truncated),
        (true, true, 1)
    );
    assert_eq!(c.frames, 0);
}
