//! The shutter in scenarios and frame sources: `[shutter]` keys and their errors,
//! the fast approach the rolling-shutter study flies (speeds, lean, heading rate,
//! lights in view at every row's time), and recordings whose truth is the middle
//! row's pose while the pixels follow the motion.

use capture::render::{Fault, RenderSettings, Renderer, Shutter};
use capture::scenario::{Scenario, ScenarioError};
use capture::synth::{self, Carried, SynthSource};
use estimator::{Camera, Pose};
use nalgebra::Vector3;
use std::path::Path;

fn shipped(name: &str) -> Scenario {
    Scenario::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
    )
    .unwrap()
}

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(text, Path::new("."))
}

/// A shipped scenario at 2 x 2 samples and without noise (fast, exact comparisons).
fn quick(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name);
    let text = std::fs::read_to_string(path).unwrap();
    parse(&format!(
        "{text}\n[render]\nsupersampling = 2\nnoise_sigma = 0\n"
    ))
    .unwrap()
}

#[test]
fn shutter_keys_load_and_default_to_global() {
    let s = shipped("rolling.toml");
    assert_eq!(s.shutter, Shutter::new(0.030, 0.004).unwrap());
    assert_eq!(s.frames, 140);
    assert_eq!(shipped("approach-global.toml").shutter, Shutter::GLOBAL);
    assert_eq!(shipped("hover.toml").shutter, Shutter::GLOBAL);
    let text = synth::describe(&s);
    assert!(
        text.contains("shutter rolling, readout 30.0 ms, exposure 4.0 ms"),
        "{text}"
    );
    let blur = parse("[shutter]\nexposure = 0.01\n[motion]\nkind = \"hover\"\n").unwrap();
    assert_eq!(blur.shutter, Shutter::new(0.0, 0.01).unwrap());
}

#[test]
fn bad_shutter_and_approach_keys_are_errors_naming_the_key() {
    let hover = "[motion]\nkind = \"hover\"\n";
    let approach = "[motion]\nkind = \"approach\"\n";
    let cases = [
        (
            format!("[shutter]\nreadout = 0.5\n{hover}"),
            "shutter.readout",
        ),
        (
            format!("[shutter]\nreadout = -0.01\n{hover}"),
            "shutter.readout",
        ),
        (
            format!("[shutter]\nexposure = 0.3\n{hover}"),
            "shutter.exposure",
        ),
        (
            format!("[shutter]\nexposure = nan\n{hover}"),
            "shutter.exposure",
        ),
        (
            format!("[shutter]\nexposure = \"4 ms\"\n{hover}"),
            "exposure",
        ),
        (format!("[shutter]\nspeed = 1\n{hover}"), "speed"),
        (
            format!("{approach}altitude = [0.8, -0.4]\n"),
            "motion.altitude",
        ),
        (format!("{approach}period = [0, 3]\n"), "motion.period"),
        (
            format!("{approach}extent_end = [0.1, -1]\n"),
            "motion.extent_end",
        ),
        (format!("{approach}duration = 0\n"), "motion.duration"),
        (format!("{approach}yaw_sway = 0.001\n"), "motion.yaw_rate"),
        (format!("{approach}yaw_rate = inf\n"), "motion.yaw_rate"),
        (format!("{approach}wobble = 1\n"), "wobble"),
    ];
    for (text, key) in cases {
        let e = match parse(&text) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(key), "`{text}` gave `{e}`, not naming `{key}`");
    }
    // No sway: the rate does not matter.
    assert!(parse(&format!("{approach}yaw_sway = 0\n")).is_ok());
}

/// Horizontal speed (m/s), yaw rate (rad/s) and tilt of the optical axis (rad) of
/// a scenario at a frame's time.
fn kinematics(s: &Scenario, frame: u64) -> (f64, f64, f64) {
    let d = 5e-4;
    let (a, b) = (s.pose_at(frame, -d), s.pose_at(frame, d));
    let v = (b.position - a.position) / (2.0 * d);
    let yaw_rate = (b.rpy().2 - a.rpy().2) / (2.0 * d);
    let axis = s.pose(frame).camera_to_target_dir(&Vector3::z());
    ((v.x * v.x + v.y * v.y).sqrt(), yaw_rate, (-axis.z).acos())
}

#[test]
fn the_approach_is_the_fast_one_with_the_lights_in_view() {
    let s = shipped("rolling.toml");
    let g = shipped("approach-global.toml");
    let cam = Camera::default_eyecam();
    let (first, last) = (s.pose(0).position.z, s.pose(s.frames - 1).position.z);
    assert!(
        (first - 0.80).abs() < 0.002 && (last - 0.41).abs() < 0.002,
        "{first} {last}"
    );
    let mut speeds = Vec::new();
    let (mut yaw_rate, mut tilt, mut margin) = (0.0f64, 0.0f64, f64::MAX);
    for f in 0..s.frames {
        assert_eq!(s.pose(f), g.pose(f), "frame {f}: the two files fly apart");
        let (v, w, tau) = kinematics(&s, f);
        speeds.push(v);
        (yaw_rate, tilt) = (yaw_rate.max(w.abs()), tilt.max(tau));
        // Every light in view at the top, middle and bottom rows' times.
        for row in [0.0, 239.5, 479.0] {
            let pose = s.pose_at(f, s.shutter.row_offset_s(row, 480));
            for l in s.target.light_positions() {
                let c = pose.target_to_camera(&Vector3::new(l.x, l.y, 0.0));
                let px = cam.project(&c).expect("in front");
                let m = px.x.min(px.y).min(639.0 - px.x).min(479.0 - px.y);
                margin = margin.min(m);
            }
        }
    }
    speeds.sort_by(f64::total_cmp);
    let (median, peak) = (speeds[speeds.len() / 2], speeds[speeds.len() - 1]);
    println!(
        "median {median:.3} m/s, peak {peak:.3} m/s, yaw rate {:.1} deg/s, tilt {:.2} deg, \
         lights {margin:.1} px inside",
        yaw_rate.to_degrees(),
        tilt.to_degrees()
    );
    assert!((0.23..=0.27).contains(&median), "median speed {median}");
    assert!((0.34..=0.40).contains(&peak), "peak speed {peak}");
    let yaw_deg = yaw_rate.to_degrees();
    assert!((25.0..=30.5).contains(&yaw_deg), "yaw rate {yaw_deg}");
    let tilt_deg = tilt.to_degrees();
    assert!((3.0..=8.0).contains(&tilt_deg), "tilt {tilt_deg}");
    assert!(margin > 12.0, "a light {margin} px from the edge");
}

#[test]
fn the_camera_leans_away_from_its_acceleration() {
    // A multirotor tilts its thrust towards the acceleration: the camera under it
    // looks the other way.
    let s = parse("[motion]\nkind = \"approach\"\nyaw = 0.7\n").unwrap();
    let mut checked = 0;
    for f in 0..140 {
        let d = 1e-3;
        let p = |dt: f64| s.pose_at(f, dt).position;
        let a = (p(d) - 2.0 * p(0.0) + p(-d)) / (d * d);
        let axis = s.pose(f).camera_to_target_dir(&Vector3::z());
        let want = -Vector3::new(a.x, a.y, 9.81 + a.z).normalize();
        assert!((axis - want).norm() < 1e-4, "frame {f}: {axis} vs {want}");
        checked += usize::from(a.xy().norm() > 0.5);
    }
    assert!(checked > 20);
}

#[test]
fn recordings_keep_the_middle_rows_pose_as_truth() {
    let (rolling, global) = (quick("rolling.toml"), quick("approach-global.toml"));
    let want: Vec<Pose> = (0..3).map(|f| rolling.pose(f)).collect();
    let dir = std::env::temp_dir().join(format!("capture-rolling-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut source = SynthSource::new(rolling.clone()).unwrap();
    synth::record(&mut source, &dir, 3, |_| {}).unwrap();
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    for (row, pose) in text.lines().skip(1).zip(&want) {
        let info = synth::FrameInfo {
            frame: row.split(',').next().unwrap().parse().unwrap(),
            t_ns: row.split(',').nth(1).unwrap().parse().unwrap(),
            kind: capture::render::FrameKind::Good,
            pose: *pose,
        };
        assert_eq!(row, synth::truth_row(&info));
    }
    let _ = std::fs::remove_dir_all(&dir);

    // The same poses through the two shutters: the global frames are the still
    // renders, the rolling ones follow the motion.
    let mut r = Renderer::new(
        rolling.camera.clone(),
        rolling.target.clone(),
        rolling.render,
    )
    .unwrap();
    let (mut a, mut b) = (
        SynthSource::new(rolling).unwrap(),
        SynthSource::new(global).unwrap(),
    );
    let mut buf = vec![0u8; a.frame_bytes()];
    let mut still = vec![0u8; a.frame_bytes()];
    for (f, pose) in want.iter().enumerate() {
        let info = b.next_frame(&mut buf).unwrap();
        assert_eq!(info.pose, *pose);
        let seed = info.frame.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ b.scenario().seed;
        r.render_into(pose, &Fault::None, seed, &mut still).unwrap();
        assert!(buf == still, "frame {f}");
        let info = a.next_frame(&mut buf).unwrap();
        assert_eq!(info.pose, *pose);
        assert!(
            buf != still,
            "frame {f}: the rolling frame is the still one"
        );
    }
}

#[test]
fn outside_poses_are_carried_through_their_frame() {
    let rate = 20.0;
    let p0 = Pose::from_rpy(Vector3::new(0.10, 0.14, 0.5), 0.02, -0.01, 0.1);
    let p1 = Pose::from_rpy(Vector3::new(0.115, 0.14, 0.5), 0.03, -0.01, 0.125);
    let c = Carried::new(&p1, Some((4, p0)), 5, rate);
    assert!((c.at(0.0).position - p1.position).norm() < 1e-12);
    // Back one frame: the previous pose.
    let back = c.at(-1.0 / rate);
    assert!((back.position - p0.position).norm() < 1e-9 && back.angle_to(&p0) < 1e-9);
    // Nothing to go on, a gap, or a jump no vehicle makes: still.
    for prev in [
        None,
        Some((1, p0)),
        Some((
            4,
            Pose {
                position: p0.position * 50.0,
                ..p0
            },
        )),
    ] {
        assert_eq!(Carried::new(&p1, prev, 5, rate).at(0.01), p1);
    }
    // A source fed from outside renders moving frames and reports the poses given.
    let mut source = SynthSource::new(quick("rolling.toml")).unwrap();
    let mut buf = vec![0u8; source.frame_bytes()];
    for pose in [p0, p1] {
        let info = source.next_frame_at(&pose, &mut buf).unwrap();
        assert_eq!(info.pose, pose);
    }
    let settings = RenderSettings {
        supersampling: 2,
        noise_sigma: 0.0,
        ..RenderSettings::default()
    };
    let s = source.scenario();
    let mut r = Renderer::new(s.camera.clone(), s.target.clone(), settings).unwrap();
    let mut want = vec![0u8; buf.len()];
    let seed = s.seed ^ 1u64.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let carried = Carried::new(&p1, Some((0, p0)), 1, s.rate);
    let pose_at = |dt: f64| carried.at(dt);
    r.render_moving_into(&pose_at, &s.shutter, &Fault::None, seed, &mut want)
        .unwrap();
    assert!(buf == want);
}
