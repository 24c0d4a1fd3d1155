//! The link's timing and gating rules, with outputs decoded by the `mavlink` crate's
//! own reader (not by our deframer).

mod common;

use common::{estimate, from_autopilot};
use mavlink_link::mavlink::dialects::common::{
    MavAutopilot, MavMessage, ATTITUDE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, TIMESYNC_DATA,
};
use mavlink_link::mavlink::{MavlinkReader, MavlinkVersion};
use mavlink_link::{Link, LinkConfig, Profile};

const MS: u64 = 1_000_000;

fn decode(datagrams: &[Vec<u8>]) -> Vec<MavMessage> {
    datagrams
        .iter()
        .map(|d| {
            let mut r = MavlinkReader::new(&d[..]);
            r.read_message::<MavMessage>(MavlinkVersion::V2).unwrap().1
        })
        .collect()
}

fn count(msgs: &[MavMessage], name: &str) -> usize {
    msgs.iter()
        .filter(|m| mavlink_link::mavlink::Message::message_name(*m) == name)
        .count()
}

fn feed_vehicle(link: &mut Link, now: u64) {
    link.receive(
        &from_autopilot(
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA::default()),
            0,
        ),
        now,
    );
    link.receive(
        &from_autopilot(&MavMessage::ATTITUDE(ATTITUDE_DATA::default()), 1),
        now,
    );
}

fn est(capture: u64) -> mavlink_link::Estimate {
    estimate(capture, [0.1, 0.1, 0.5], [0.0; 3], [0.01; 6])
}

#[test]
fn px4_refuses_landing_target_without_fresh_vehicle_state() {
    let mut link = Link::new(LinkConfig::default()).unwrap();
    let mut out = Vec::new();
    link.on_estimate(&est(100 * MS));
    link.poll(110 * MS, &mut out);
    let msgs = decode(&out);
    assert_eq!(count(&msgs, "LANDING_TARGET"), 0);
    assert_eq!(
        count(&msgs, "VISION_POSITION_ESTIMATE"),
        1,
        "pose estimate needs no vehicle state"
    );
    assert_eq!(link.status(110 * MS).sent.no_vehicle_state, 1);

    feed_vehicle(&mut link, 200 * MS);
    out.clear();
    link.on_estimate(&est(300 * MS));
    link.poll(310 * MS, &mut out);
    assert_eq!(count(&decode(&out), "LANDING_TARGET"), 1);

    // 250 ms default max age: at 500 ms the 200 ms state is stale.
    out.clear();
    link.on_estimate(&est(490 * MS));
    link.poll(500 * MS, &mut out);
    assert_eq!(count(&decode(&out), "LANDING_TARGET"), 0);
    assert_eq!(link.status(500 * MS).sent.stale_vehicle_state, 1);
}

#[test]
fn ardupilot_sends_without_vehicle_state() {
    let cfg = LinkConfig {
        profile: Profile::ArduPilot,
        ..LinkConfig::default()
    };
    let mut link = Link::new(cfg).unwrap();
    let mut out = Vec::new();
    link.on_estimate(&est(100 * MS));
    link.poll(110 * MS, &mut out);
    assert_eq!(count(&decode(&out), "LANDING_TARGET"), 1);
}

#[test]
fn stream_is_rate_limited_heartbeat_and_timesync_at_1hz() {
    // Estimates at 100 Hz, polls at 500 Hz for 5 s, rate 20 Hz.
    let cfg = LinkConfig {
        profile: Profile::ArduPilot,
        rate_hz: 20.0,
        ..LinkConfig::default()
    };
    let mut link = Link::new(cfg).unwrap();
    let mut out = Vec::new();
    for tick in 0..2500u64 {
        let now = 1_000 * MS + tick * 2 * MS;
        if tick % 5 == 0 {
            link.on_estimate(&est(now - 20 * MS));
        }
        link.poll(now, &mut out);
    }
    let msgs = decode(&out);
    let lt = count(&msgs, "LANDING_TARGET");
    assert!(
        (99..=101).contains(&lt),
        "{lt} landing targets in 5 s at 20 Hz"
    );
    assert_eq!(count(&msgs, "VISION_POSITION_ESTIMATE"), lt);
    assert_eq!(count(&msgs, "HEARTBEAT"), 5);
    assert_eq!(count(&msgs, "TIMESYNC"), 5);
    // 500 estimates given = sent + superseded + at most the last one, still waiting.
    let sent = link.status(0).sent;
    let accounted = sent.estimates_superseded + lt as u64;
    assert!(accounted == 500 || accounted == 499, "{accounted}");
}

#[test]
fn stale_estimates_are_not_sent_twice_or_late() {
    let cfg = LinkConfig {
        profile: Profile::ArduPilot,
        ..LinkConfig::default()
    };
    let mut link = Link::new(cfg).unwrap();
    let mut out = Vec::new();
    link.on_estimate(&est(0));
    link.poll(400 * MS, &mut out); // 300 ms max age
    link.poll(500 * MS, &mut out);
    assert_eq!(count(&decode(&out), "LANDING_TARGET"), 0);
    assert_eq!(link.status(0).sent.estimates_stale, 1);
}

#[test]
fn heartbeat_tracked_and_lost_after_3_s() {
    let mut link = Link::new(LinkConfig::default()).unwrap();
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        ..HEARTBEAT_DATA::default()
    });
    link.receive(&from_autopilot(&hb, 0), 1_000 * MS);
    assert!(!link.status(4_000 * MS).autopilot.unwrap().lost);
    assert!(link.status(4_001 * MS).autopilot.unwrap().lost);
}

#[test]
fn timesync_request_is_answered_with_receive_time() {
    let mut link = Link::new(LinkConfig::default()).unwrap();
    let req = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 42,
        target_system: 0,
        target_component: 0,
    });
    link.receive(&from_autopilot(&req, 0), 777 * MS);
    let mut out = Vec::new();
    link.poll(778 * MS, &mut out);
    let answer = decode(&out).into_iter().find_map(|m| match m {
        MavMessage::TIMESYNC(t) if t.tc1 != 0 => Some(t),
        _ => None,
    });
    let t = answer.expect("an answer");
    assert_eq!(
        (t.tc1, t.ts1, t.target_system, t.target_component),
        (777_000_000, 42, 1, 1)
    );
}

#[test]
fn foreign_systems_are_ignored() {
    let mut link = Link::new(LinkConfig {
        target_system: 2,
        ..LinkConfig::default()
    })
    .unwrap();
    feed_vehicle(&mut link, 0);
    assert_eq!(link.status(0).vehicle.foreign, 2);
    assert_eq!(link.status(0).vehicle.taken, 0);
}
