//! The tally against the summary it replaces (every message kept, figures computed
//! at the end), its bounds over a long run, and the awkward orders of arrival.

use std::collections::HashMap;

use super::*;

const MS: u64 = 1_000_000;

/// The two stamps bounding a stage of a pose message.
type StagePair = fn(&PoseMsg) -> (u64, u64);

/// A deterministic generator (xorshift64*), so the runs are the same every time.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in `lo..hi`.
    fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
    /// Uniform in -1..1.
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// What the summary used to compute from every message kept (the code it had).
mod old {
    use super::*;

    pub fn spread(mut v: Vec<f64>) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Spread {
            n: v.len() as u64,
            p50: at(0.5),
            p99: at(0.99),
            max: v[v.len() - 1],
        })
    }

    pub fn errors(poses: &[PoseMsg], refs: &HashMap<u64, ReferencePose>) -> [Option<Spread>; 2] {
        let (mut pos_mm, mut att_deg) = (Vec::new(), Vec::new());
        for p in poses.iter().filter(|p| p.is_valid()) {
            let Some(r) = refs.get(&p.capture_ns) else {
                continue;
            };
            let d: f64 = (0..3)
                .map(|i| (p.position[i] - r.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            pos_mm.push(d * 1000.0);
            att_deg.push(angle_between(p.quaternion_wxyz, r.quaternion_wxyz).to_degrees());
        }
        [spread(pos_mm), spread(att_deg)]
    }

    pub fn stage(poses: &[PoseMsg], f: StagePair, all: bool) -> Option<Spread> {
        spread(
            poses
                .iter()
                .filter(|p| all || exposed(p))
                .map(f)
                .filter(|(a, b)| *a > 0 && b >= a)
                .map(|(a, b)| (b - a) as f64 * 1e-6)
                .collect(),
        )
    }

    pub fn commands(poses: &[PoseMsg], firsts: &[(u64, u64)]) -> [Option<Spread>; 2] {
        let by_sequence: HashMap<u64, &PoseMsg> =
            poses.iter().map(|p| (p.frame_sequence, p)).collect();
        let since = |stamp: fn(&PoseMsg) -> u64| -> Vec<f64> {
            firsts
                .iter()
                .filter_map(|(seq, t)| {
                    let p = by_sequence.get(seq).filter(|p| exposed(p))?;
                    let from = stamp(p);
                    (from > 0 && *t >= from).then(|| (t - from) as f64 * 1e-6)
                })
                .collect()
        };
        [
            spread(since(|p| p.frame_publish_ns)),
            spread(since(|p| p.capture_ns)),
        ]
    }
}

/// The same figures within the histograms' precision: n exact, max to the fine
/// unit, percentiles within 0.1 % (or 512 fine units near zero).
fn assert_close(name: &str, got: Option<Spread>, want: Option<Spread>) {
    let (Some(g), Some(w)) = (got, want) else {
        assert_eq!(got.is_none(), want.is_none(), "{name}: {got:?} vs {want:?}");
        return;
    };
    assert_eq!(g.n, w.n, "{name}: n");
    assert!(
        (g.max - w.max).abs() <= 1e-6 * (1.0 + w.max),
        "{name}: max {g:?} vs {w:?}"
    );
    for (q, a, b) in [("p50", g.p50, w.p50), ("p99", g.p99, w.p99)] {
        assert!(
            (a - b).abs() <= 1e-3 * b + 6e-4,
            "{name}: {q} {g:?} vs {w:?}"
        );
    }
}

enum Msg {
    Ref(ReferencePose),
    Pose(PoseMsg),
    Cmd(ControlCommand),
}

/// A synthetic run of `n` frames: poses with every stage stamped, some refused,
/// some corrupt (no exposure), some missing a stamp; references mostly before
/// their pose, some after, some missing, some sent twice; the first command of most
/// poses (a few before their pose), repeated commands and mode changes.
fn synthetic_run(n: u64, rng: &mut Rng) -> Vec<Msg> {
    let codes = [3u16, 7, 7, 9, 77];
    let mut out = Vec::new();
    let mut late_refs: Vec<(u64, ReferencePose)> = Vec::new();
    let mode = |i: u64| {
        [ControlMode::Hover, ControlMode::Descend, ControlMode::Hold][(i / 97 % 3) as usize]
    };
    for i in 0..n {
        let capture = 1_000_000_000 + i * 33 * MS + rng.range(0, MS);
        let bad = rng.range(0, 50) == 0;
        let sent = if bad {
            capture
        } else {
            capture + rng.range(20 * MS, 30 * MS)
        };
        let receive = sent + rng.range(50_000, 500_000);
        let start = receive + rng.range(0, 100_000);
        let end = start + rng.range(MS, 3 * MS);
        let truth = [rng.unit(), rng.unit(), 1.0 + rng.unit()];
        let valid = !bad && rng.range(0, 5) != 0;
        let reason = if bad {
            estimator::Reason::BadFrame.code()
        } else if valid {
            0
        } else {
            codes[rng.range(0, codes.len() as u64) as usize]
        };
        let noise = rng.range(1, 30) as f64 * 1e-3;
        let half = (rng.unit() * 0.02).to_radians() / 2.0;
        let p = PoseMsg {
            frame_sequence: i,
            capture_ns: if i % 101 == 5 { 0 } else { capture },
            frame_publish_ns: sent,
            receive_ns: receive,
            estimate_start_ns: start,
            estimate_end_ns: end,
            publish_ns: end + rng.range(10_000, 100_000),
            position: [truth[0] + noise * rng.unit(), truth[1], truth[2] - noise],
            quaternion_wxyz: [half.cos(), half.sin(), 0.0, 0.0],
            frames_dropped: (rng.range(0, 10) == 0) as u32,
            valid: valid as u8,
            reason,
            ..Default::default()
        };
        let r = ReferencePose {
            t_ns: capture,
            position: truth,
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        match rng.range(0, 20) {
            0 | 1 => {}                                  // missing
            2 => late_refs.push((i + 3, r)),             // after its pose
            3 => out.extend([Msg::Ref(r), Msg::Ref(r)]), // sent twice
            _ => out.push(Msg::Ref(r)),
        }
        let c = ControlCommand {
            t_ns: p.publish_ns + rng.range(MS, 5 * MS),
            pose_sequence: i,
            pose_capture_ns: p.capture_ns,
            mode: mode(i) as u32,
            ..Default::default()
        };
        let repeat = ControlCommand {
            t_ns: c.t_ns + 10 * MS,
            ..c
        };
        match rng.range(0, 30) {
            0 => out.extend([Msg::Cmd(c), Msg::Pose(p)]), // before its pose
            1 => out.push(Msg::Pose(p)),                  // no command
            _ => out.extend([Msg::Pose(p), Msg::Cmd(c), Msg::Cmd(repeat)]),
        }
        while let Some(k) = late_refs.iter().position(|(at, _)| *at == i) {
            out.push(Msg::Ref(late_refs.swap_remove(k).1));
        }
    }
    out
}

#[test]
fn the_online_summary_equals_the_one_from_every_message_kept() {
    let msgs = synthetic_run(3000, &mut Rng(0x9e37_79b9_7f4a_7c15));
    let mut t = Tally::new();
    // What the collector used to keep.
    let mut poses = Vec::new();
    let mut refs = HashMap::new();
    let mut firsts = Vec::new();
    let mut modes: Vec<(u64, ControlMode)> = Vec::new();
    let mut last = 0;
    for m in &msgs {
        match m {
            Msg::Ref(r) => {
                t.reference(r);
                refs.insert(r.t_ns, *r);
            }
            Msg::Pose(p) => {
                t.pose(p);
                poses.push(*p);
            }
            Msg::Cmd(c) => {
                t.command(c);
                if c.pose_capture_ns != 0 && c.pose_capture_ns != last {
                    last = c.pose_capture_ns;
                    firsts.push((c.pose_sequence, c.t_ns));
                }
                let m = c.mode().unwrap();
                if modes.last().is_none_or(|(_, prev)| *prev != m) {
                    modes.push((c.t_ns, m));
                }
            }
        }
    }
    assert_eq!(t.poses, poses.len() as u64);
    assert_eq!(
        t.valid,
        poses.iter().filter(|p| p.is_valid()).count() as u64
    );
    let dropped: u64 = poses.iter().map(|p| p.frames_dropped as u64).sum();
    assert_eq!(t.frames_dropped, dropped);
    let mut refused: Vec<(u16, u64)> = Vec::new();
    for p in poses.iter().filter(|p| !p.is_valid()) {
        match refused.iter_mut().find(|(c, _)| *c == p.reason) {
            Some((_, k)) => *k += 1,
            None => refused.push((p.reason, 1)),
        }
    }
    assert_eq!(t.refused(), &refused[..]);
    assert_eq!(t.refused_other, 0);
    let with_ref = poses
        .iter()
        .filter(|p| refs.contains_key(&p.capture_ns))
        .count();
    assert_eq!(t.with_reference, with_ref as u64);
    assert!(with_ref > 2500 && with_ref < 3000, "{with_ref}");

    let [pos, att] = old::errors(&poses, &refs);
    assert_close("position", t.position_error.spread(), pos);
    assert_close("attitude", t.attitude_error.spread(), att);
    let l = &t.latency;
    let stages: [(&Dist, StagePair, bool); 7] = [
        (&l.camera, |p| (p.capture_ns, p.frame_publish_ns), false),
        (
            &l.sent_to_received,
            |p| (p.frame_publish_ns, p.receive_ns),
            true,
        ),
        (
            &l.received_to_estimate,
            |p| (p.receive_ns, p.estimate_start_ns),
            true,
        ),
        (
            &l.estimate,
            |p| (p.estimate_start_ns, p.estimate_end_ns),
            true,
        ),
        (
            &l.estimate_to_sent,
            |p| (p.estimate_end_ns, p.publish_ns),
            true,
        ),
        (
            &l.frame_to_pose,
            |p| (p.frame_publish_ns, p.publish_ns),
            true,
        ),
        (&l.exposure_to_pose, |p| (p.capture_ns, p.publish_ns), false),
    ];
    for (i, (d, f, all)) in stages.into_iter().enumerate() {
        assert_close(
            &format!("stage {i}"),
            d.spread(),
            old::stage(&poses, f, all),
        );
    }
    let [own, total] = old::commands(&poses, &firsts);
    assert!(own.is_some_and(|s| s.n > 2500), "{own:?}");
    assert_close("capture -> command", t.capture_to_command.spread(), own);
    assert_close("exposure -> command", t.exposure_to_command.spread(), total);
    let t0 = modes[0].0;
    let want: Vec<(u64, ControlMode)> = modes.iter().map(|(t, m)| (t - t0, *m)).collect();
    assert!(want.len() < MAX_MODE_CHANGES);
    assert_eq!(t.modes.changes().collect::<Vec<_>>(), want);
    assert_eq!(t.modes.earlier(), 0);
}

/// Every container's length and capacity, and the histograms' sizes.
fn sizes(t: &Tally) -> Vec<(&'static str, usize, usize)> {
    let l = &t.latency;
    let dists = [
        &t.position_error,
        &t.attitude_error,
        &t.capture_to_command,
        &t.exposure_to_command,
        &l.camera,
        &l.sent_to_received,
        &l.received_to_estimate,
        &l.estimate,
        &l.estimate_to_sent,
        &l.frame_to_pose,
        &l.exposure_to_pose,
    ];
    let counts: usize = dists.iter().map(|d| d.hist.distinct_values()).sum();
    vec![
        ("references", t.references.len(), t.references.capacity()),
        (
            "waiting poses",
            t.waiting_poses.len(),
            t.waiting_poses.capacity(),
        ),
        (
            "recent poses",
            t.recent_poses.len(),
            t.recent_poses.capacity(),
        ),
        (
            "waiting commands",
            t.waiting_commands.len(),
            t.waiting_commands.capacity(),
        ),
        (
            "mode changes",
            t.modes.changes.len(),
            t.modes.changes.capacity(),
        ),
        ("refusal reasons", t.refused.len(), t.refused.capacity()),
        ("histogram counts", counts, counts),
    ]
}

#[test]
fn two_hundred_thousand_messages_stay_within_every_bound() {
    let mut t = Tally::new();
    let before = sizes(&t);
    let mut rng = Rng(7);
    let n = 200_000u64;
    for i in 0..n {
        let capture = 1_000_000_000 + i * 5 * MS;
        // A reference for most frames, in the poses' time base for the first half,
        // then one that never matches (another clock): the poses then all wait.
        let t_ref = if i < n / 2 {
            capture
        } else {
            capture - 10_000 * MS
        };
        if i % 7 != 0 {
            t.reference(&ReferencePose {
                t_ns: t_ref,
                ..Default::default()
            });
        }
        let valid = i % 3 != 0;
        t.pose(&PoseMsg {
            frame_sequence: i,
            capture_ns: capture,
            frame_publish_ns: capture + rng.range(MS, 30 * MS),
            publish_ns: capture + rng.range(30 * MS, 40 * MS),
            valid: valid as u8,
            // Many distinct codes, as a corrupt stream could carry.
            reason: if valid { 0 } else { (i % 1000) as u16 },
            ..Default::default()
        });
        // Commands of poses never seen, and a mode flapping at every command.
        t.command(&ControlCommand {
            t_ns: capture + 40 * MS,
            pose_sequence: if i % 2 == 0 { i } else { u64::MAX - i },
            pose_capture_ns: capture,
            mode: (i % 2) as u32 + 3,
            ..Default::default()
        });
    }
    let bounds = [
        MAX_REFERENCES,
        MAX_WAITING_POSES,
        MAX_RECENT_POSES,
        MAX_WAITING_COMMANDS,
        MAX_MODE_CHANGES,
        MAX_REASONS,
        usize::MAX,
    ];
    for (((name, len, cap), (_, _, cap0)), bound) in sizes(&t).into_iter().zip(before).zip(bounds) {
        assert!(len <= bound, "{name}: {len} > {bound}");
        assert!(cap <= cap0, "{name}: capacity grew from {cap0} to {cap}");
    }
    // The windows were used to their bounds, not left empty.
    assert_eq!(t.waiting_poses.len(), MAX_WAITING_POSES);
    assert_eq!(t.recent_poses.len(), MAX_RECENT_POSES);
    assert_eq!(t.waiting_commands.len(), MAX_WAITING_COMMANDS);
    assert_eq!(t.modes.changes.len(), MAX_MODE_CHANGES);
    assert_eq!(t.modes.earlier(), n - MAX_MODE_CHANGES as u64);
    // At 5 ms a frame the 2 s window holds 400 references of the newest's time.
    assert!(t.references.len() <= 401, "{}", t.references.len());
    assert_eq!(t.poses, n);
    assert!(t.refused_other > 0);
    assert!(t.with_reference > n / 3, "{}", t.with_reference);
    assert_eq!(t.capture_to_command.spread().map(|s| s.n), Some(n / 2));
}

#[test]
fn percentiles_are_nearest_rank_within_three_significant_digits() {
    let mut d = Dist::latency();
    assert!(d.spread().is_none());
    for v in (1..=100).rev() {
        d.record(v * MS);
    }
    let s = d.spread().unwrap();
    assert_eq!(s.n, 100);
    assert_eq!(s.max, 100.0);
    assert!((s.p50 - 50.0).abs() <= 0.05, "{s:?}");
    assert!((s.p99 - 99.0).abs() <= 0.1, "{s:?}");
    // One value, or all equal: exact.
    let mut one = Dist::latency();
    one.record(25 * MS);
    one.record(25 * MS);
    assert_eq!(
        one.spread().map(|s| (s.p50, s.p99, s.max)),
        Some((25.0, 25.0, 25.0))
    );
}

fn at(t_ns: u64, x: f64) -> ReferencePose {
    ReferencePose {
        t_ns,
        position: [x, 0.0, 1.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    }
}

fn pose_at(seq: u64, capture_ns: u64) -> PoseMsg {
    PoseMsg {
        frame_sequence: seq,
        capture_ns,
        position: [0.0, 0.0, 1.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        valid: 1,
        ..Default::default()
    }
}

#[test]
fn late_missing_and_duplicated_references_are_joined_or_left_out() {
    let s = 1_000_000_000;
    let mut t = Tally::new();
    // After its pose: joined when it comes (10 mm).
    t.pose(&pose_at(0, 10 * s));
    t.reference(&at(10 * s, 0.010));
    // Twice the same time: the newer one, as a map by time kept (20 mm); two poses
    // of that time both count.
    t.reference(&at(11 * s, 0.5));
    t.reference(&at(11 * s, 0.020));
    t.pose(&pose_at(1, 11 * s));
    t.pose(&pose_at(2, 11 * s));
    // Never a reference: left waiting, then given up once the references moved on.
    t.pose(&pose_at(3, 12 * s));
    assert_eq!(t.waiting_poses.len(), 1);
    t.reference(&at(15 * s, 0.0));
    assert!(t.waiting_poses.is_empty());
    // Its reference, too late to count; a pose older than every reference kept.
    t.reference(&at(12 * s, 1.0));
    t.pose(&pose_at(4, 5 * s));
    assert_eq!(t.with_reference, 3);
    let e = t.position_error.spread().unwrap();
    assert_eq!((e.n, e.max), (3, 20.0));
    assert!((e.p50 - 20.0).abs() < 1e-9, "{e:?}");
    // A command of a pose that never came, and one whose pose came after it.
    t.command(&ControlCommand {
        t_ns: 21 * s,
        pose_sequence: 99,
        pose_capture_ns: 20 * s,
        ..Default::default()
    });
    t.command(&ControlCommand {
        t_ns: 22 * s + 2 * MS,
        pose_sequence: 5,
        pose_capture_ns: 22 * s,
        ..Default::default()
    });
    let mut p = pose_at(5, 22 * s);
    p.frame_publish_ns = 22 * s + MS;
    t.pose(&p);
    let c = t.capture_to_command.spread().unwrap();
    assert_eq!((c.n, c.max), (1, 1.0));
    assert_eq!(t.waiting_commands.len(), 1);
}

#[test]
fn garbage_messages_never_panic() {
    let mut t = Tally::new();
    let nan = f64::NAN;
    t.reference(&ReferencePose {
        t_ns: u64::MAX,
        position: [nan, f64::INFINITY, 0.0],
        quaternion_wxyz: [nan; 4],
        ..Default::default()
    });
    for (seq, capture) in [(0, u64::MAX), (u64::MAX, 0), (1, 1), (1, u64::MAX)] {
        t.pose(&PoseMsg {
            frame_sequence: seq,
            capture_ns: capture,
            frame_publish_ns: u64::MAX,
            receive_ns: 1,
            estimate_start_ns: u64::MAX,
            estimate_end_ns: 0,
            publish_ns: u64::MAX,
            position: [nan, -f64::INFINITY, 1e300],
            quaternion_wxyz: [2.0, nan, 0.0, 0.0],
            frames_dropped: u32::MAX,
            valid: (seq % 2) as u8 * 7,
            reason: u16::MAX,
            ..Default::default()
        });
        t.command(&ControlCommand {
            t_ns: 0,
            pose_sequence: seq,
            pose_capture_ns: capture,
            mode: u32::MAX,
            ..Default::default()
        });
    }
    assert_eq!(t.poses, 4);
    assert_eq!(t.with_reference, 2);
    assert!(t.modes.is_empty());
    let text = crate::summary::render(&t) + &crate::summary::control(&t);
    assert!(text.contains("refused: code 65535 1"), "{text}");
    // And an empty run.
    let empty = crate::summary::render(&Tally::new());
    assert!(empty.contains("poses: 0 (0 valid)") && empty.contains("(no data)"));
}
