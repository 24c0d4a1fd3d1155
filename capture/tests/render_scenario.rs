//! Scenario files: the shipped examples load, poses are deterministic and smooth,
//! grids keep the target in view (checked by projecting it), and bad files are
//! errors that name the key.

use capture::scenario::{Scenario, ScenarioError};
use estimator::Camera;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

fn examples() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml_str(text, Path::new("."))
}

#[test]
fn shipped_scenarios_load_and_time_runs_at_their_rate() {
    let all = examples();
    assert!(all.len() >= 5, "{all:?}");
    for path in all {
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(s.frames > 0);
        assert_eq!(s.t_ns(0), 0);
        assert_eq!(s.t_ns(20), (20.0 * 1e9 / s.rate).round() as u64);
        for f in [0, s.frames / 2, s.frames - 1] {
            let p = s.pose(f);
            assert!(
                p.is_finite() && p.position.z > 0.1,
                "{}: frame {f}",
                path.display()
            );
        }
    }
}

#[test]
fn poses_are_deterministic_for_a_seed_and_change_with_it() {
    let text = "seed = 9\n[motion]\nkind = \"wander\"\n";
    let (a, b) = (parse(text).unwrap(), parse(text).unwrap());
    let c = parse(&text.replace("9", "10")).unwrap();
    for f in [0, 17, 150] {
        assert_eq!(a.pose(f), b.pose(f));
    }
    assert_ne!(a.pose(17), c.pose(17));
    let (mut sa, mut sb) = (a.schedule(), b.schedule());
    assert!((0..100).all(|_| sa.next_kind() == sb.next_kind()));
}

#[test]
fn motion_is_smooth_and_stays_in_its_bounds() {
    let s = parse("[motion]\nkind = \"hover\"\ncentre = [0.1, 0.14, 0.6]\nsway = [0.01, 0.02, 0.005]\ntilt = 0.05\n").unwrap();
    for f in 0..400 {
        let p = s.pose(f);
        let d = p.position - Vector3::new(0.1, 0.14, 0.6);
        assert!(d.x.abs() <= 0.01 + 1e-9 && d.y.abs() <= 0.02 + 1e-9 && d.z.abs() <= 0.005 + 1e-9);
        let (roll, pitch, _) = p.rpy();
        assert!(roll.abs() <= 0.05 + 1e-9 && pitch.abs() <= 0.05 + 1e-9);
        // 50 ms apart: no jumps (sway periods are seconds).
        assert!((s.pose(f + 1).position - p.position).norm() < 0.005);
    }
    let d = parse("[motion]\nkind = \"descent\"\nstart = [0.1, 0.1, 0.9]\nend = [0.1, 0.1, 0.3]\nhold = 1.0\nduration = 4.0\nsway = [0, 0, 0]\n").unwrap();
    assert!((d.pose(0).position.z - 0.9).abs() < 1e-9);
    assert!((d.pose(20 * 6).position.z - 0.3).abs() < 1e-9);
    assert!((1..120).all(|f| d.pose(f).position.z <= d.pose(f - 1).position.z + 1e-12));
}

#[test]
fn grid_poses_lie_in_their_cells_with_the_target_in_view() {
    let s =
        Scenario::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/grid.toml")).unwrap();
    let cam = Camera::default_eyecam();
    assert_eq!(s.frames, 4 * 3 * 10);
    let bands = [[0.30, 0.45], [0.45, 0.60], [0.60, 0.75], [0.75, 0.90]];
    let tilts = [[0.0, 0.035], [0.035, 0.087], [0.087, 0.175]];
    for f in 0..s.frames {
        let p = s.pose(f);
        let cell = (f / 10) as usize;
        let (alt, tilt) = (bands[cell / 3], tilts[cell % 3]);
        assert!(
            p.position.z >= alt[0] - 1e-9 && p.position.z <= alt[1] + 1e-9,
            "frame {f}"
        );
        let (roll, pitch, _) = p.rpy();
        let tau = (roll * roll + pitch * pitch).sqrt();
        assert!(
            tau >= tilt[0] - 1e-9 && tau <= tilt[1] + 1e-9,
            "frame {f}: tilt {tau}"
        );
        let corners =
            s.target.gratings.iter().flat_map(|g| {
                [(g.start, g.band[0]), (g.end, g.band[1])].map(|(a, b)| g.point(a, b))
            });
        for q in s.target.light_positions().into_iter().chain(corners) {
            let px = cam
                .project(&p.target_to_camera(&Vector3::new(q.x, q.y, 0.0)))
                .expect("in front");
            assert!(cam.contains(&px, 2.0), "frame {f}: {q} at {px}");
        }
    }
}

fn err_of(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_files_are_errors_naming_the_key() {
    let base = "[motion]\nkind = \"hover\"\n";
    let cases = [
        (format!("fps = 20\n{base}"), "fps"),
        (format!("{base}speed = 3\n"), "speed"),
        (
            "[motion]\nkind = \"descent\"\nhold = 1.0\nspeed = 3\n".to_string(),
            "motion.speed",
        ),
        (
            "[motion]\nkind = \"descent\"\nsway = [0, -1, 0]\n".to_string(),
            "motion.sway",
        ),
        (format!("rate = -1\n{base}"), "rate"),
        (format!("frames = 0\n{base}"), "frames"),
        (format!("{base}tilt = -0.1\n"), "motion.tilt"),
        (format!("{base}centre = [0, 0, -1]\n"), "motion.centre"),
        (format!("{base}[faults]\nsnow = 1.5\n"), "faults.snow"),
        (
            format!("{base}[faults]\nsnow = 0.6\ntint = 0.6\n"),
            "faults",
        ),
        (
            format!("{base}[faults]\nblackout_frames = [5, 2]\n"),
            "faults.blackout_frames",
        ),
        (format!("{base}[faults]\nsmoke = 0.1\n"), "smoke"),
        (
            format!("{base}[render]\nsupersampling = 12\n"),
            "render.supersampling",
        ),
        ("[motion]\nkind = \"spiral\"\n".to_string(), "spiral"),
        ("seed = 1\n".to_string(), "motion"),
        (
            format!("camera = \"/nonexistent/cam.yaml\"\n{base}"),
            "nonexistent",
        ),
        (
            "[motion]\nkind = \"grid\"\naltitudes = [[0.05, 0.06]]\ntilts = [[0, 0.01]]\n"
                .to_string(),
            "motion.altitudes",
        ),
        ("= = =".to_string(), "scenario"),
    ];
    for (text, key) in cases {
        let e = err_of(&text);
        assert!(
            e.contains(key),
            "`{text}` gave `{e}`, which does not name `{key}`"
        );
    }
    assert!(Scenario::load("/nonexistent/scenario.toml").is_err());
}
