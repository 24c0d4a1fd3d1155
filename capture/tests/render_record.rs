//! Recordings and the frame-source API: truth.csv in the samples' exact format,
//! PNG frames, poses fed from outside, and errors instead of panics.

mod render_support;

use capture::scenario::Scenario;
use capture::synth::{self, SynthError, SynthSource, TRUTH_HEADER};
use estimator::{Camera, Pose, RgbImage};
use nalgebra::Vector3;
use render_support::{light_window, load_png, red_centroid, samples_dir, truth};
use std::path::{Path, PathBuf};

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml_str(text, Path::new(".")).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("capture-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn recordings_match_the_samples_format() {
    let s = scenario(
        "seed = 4\nframes = 12\n[motion]\nkind = \"hover\"\n[faults]\nsnow = 0.2\ntint = 0.2\nblack = 0.2\n",
    );
    let want: Vec<Pose> = (0..12).map(|f| s.pose(f)).collect();
    let mut source = SynthSource::new(s).unwrap();
    let dir = temp_dir("record");
    let summary = synth::record(&mut source, &dir, 12, |_| {}).unwrap();
    assert_eq!(summary.frames, 12);

    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert_eq!(header, TRUTH_HEADER);
    if let Some(samples) = samples_dir() {
        let theirs = std::fs::read_to_string(samples.join("static/truth.csv")).unwrap();
        assert_eq!(header, theirs.lines().next().unwrap());
    }
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), 12);
    for (i, row) in rows.iter().enumerate() {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f.len(), 13, "{row}");
        assert_eq!(f[0], i.to_string());
        assert_eq!(f[1], (i as u64 * 50_000_000).to_string());
        assert!(
            ["good", "snow", "tint", "redblob", "black"].contains(&f[2]),
            "{row}"
        );
        for (k, field) in f[3..].iter().enumerate() {
            let decimals = field.split('.').nth(1).map_or(0, str::len);
            assert_eq!(
                decimals,
                if k < 3 { 6 } else { 8 },
                "column {} of {row}",
                k + 3
            );
        }
        assert!(f[6].parse::<f64>().unwrap() >= 0.0, "qw < 0 in {row}");
    }
    // The truth reads back as the scenario's poses, and every frame decodes.
    for (i, (frame, _, pose)) in truth(&dir.join("truth.csv")).into_iter().enumerate() {
        assert_eq!(frame, i);
        assert!((pose.position - want[i].position).norm() < 1e-5);
        assert!(pose.angle_to(&want[i]) < 1e-6);
        let (w, h, data) = load_png(&dir.join(format!("frames/{i:06}.png")));
        assert_eq!((w, h, data.len()), (640, 480, 640 * 480 * 3));
    }
    let kinds: u64 = summary.kinds.iter().sum();
    assert_eq!(kinds, 12);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn mcap_recordings_hold_every_frame_and_its_truth() {
    let s = scenario("seed = 2\nframes = 5\n[motion]\nkind = \"hover\"\n");
    let want: Vec<u64> = (0..5).map(|f| s.t_ns(f)).collect();
    let mut source = SynthSource::new(s).unwrap();
    let path = temp_dir("mcap").with_extension("mcap");
    let summary = synth::record_to(&mut source, None, Some(&path), 5, |_| {}).unwrap();
    assert_eq!(summary.frames, 5);
    let bytes = std::fs::read(&path).unwrap();
    let (mut images, mut truths) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/camera/image" => {
                // A RawImage of 640x480 rgb8 carries the whole frame.
                assert!(m.data.len() > 640 * 480 * 3, "{}", m.data.len());
                images.push(m.log_time);
            }
            "/reference" => truths.push(m.log_time),
            _ => {}
        }
    }
    assert_eq!(images, want);
    assert_eq!(truths, want);
    std::fs::remove_file(&path).ok();
}

#[test]
fn poses_fed_from_outside_are_rendered_and_reported() {
    let s = scenario("[motion]\nkind = \"hover\"\n");
    let cam = Camera::default_eyecam();
    let target = s.target.clone();
    let fed = |f: u64| {
        Pose::from_rpy(
            Vector3::new(0.1 + 0.002 * f as f64, 0.14, 0.5),
            0.02,
            -0.01,
            0.05 * f as f64,
        )
    };
    let mut source = SynthSource::new(s)
        .unwrap()
        .with_pose_feed(move |f, _t| (f != 2).then(|| fed(f)));
    let mut buf = vec![0u8; source.frame_bytes()];
    for f in 0..4u64 {
        match source.next_frame(&mut buf) {
            Ok(info) => {
                assert_eq!(info.frame, f);
                assert_eq!(info.t_ns, f * 50_000_000);
                assert_eq!(info.pose, fed(f));
                let img = RgbImage::new(640, 480, 1920, &buf).unwrap();
                let (c, r) = light_window(&cam, &target, &info.pose, 1).expect("light B in view");
                let got = red_centroid(&img, c, r).expect("light B");
                assert!(
                    (got - c).norm() < 0.2,
                    "frame {f}: light B at {got}, pose puts it at {c}"
                );
            }
            Err(SynthError::NoPose { frame }) => assert_eq!((frame, f), (2, 2)),
            Err(e) => panic!("frame {f}: {e}"),
        }
    }
    assert_eq!(source.position(), 4);
    // A wrong buffer or an impossible pose is an error, and the source goes on.
    let mut short = vec![0u8; 10];
    assert!(source.next_frame(&mut short).is_err());
    let under = Pose::from_rpy(Vector3::new(0.0, 0.0, -1.0), 0.0, 0.0, 0.0);
    assert!(source.next_frame_at(&under, &mut buf).is_err());
    assert!(source.next_frame(&mut buf).is_ok());
}

#[test]
fn the_synth_binary_renders_and_refuses_bad_input() {
    let exe = env!("CARGO_BIN_EXE_synth");
    let out = temp_dir("cli").with_extension("png");
    let ok = std::process::Command::new(exe)
        .args(["render", "--pose", "0.1,0.14,0.6,0,0,0.1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(load_png(&out).0, 640);
    std::fs::remove_file(&out).ok();
    let bad = std::process::Command::new(exe)
        .args(["render", "--pose", "0.1,0.14", "--out", "/tmp/x.png"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--pose"));
    let missing = std::process::Command::new(exe)
        .args(["record", "/nonexistent.toml", "--out", "/tmp/none"])
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent.toml"));
}
