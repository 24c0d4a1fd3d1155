//! The `[exposure]` table against what it means: without it (or with keys that
//! change nothing) the bytes are today's; an auto-exposure step scales the room-lit
//! pixels by the drawn level and holds it; mains flicker through a rolling shutter
//! bands the rows as the predicted cosine and a whole-period exposure removes it;
//! dimming lowers the target's own light by the predicted factor and leaves the
//! floor alone; bad keys are errors naming them.
//!
//! Noise is off and the camera still, so frames compare exactly. Which pixels are
//! room-lit and which emitted is measured, not assumed: a render whose ambient gain
//! is 0 keeps only the emitted light ([`Renderer::set_exposure`]).

use capture::render::exposure::RowGain;
use capture::render::{Fault, Renderer};
use capture::scenario::{Scenario, ScenarioError};
use capture::synth::SynthSource;
use std::path::Path;

const W: usize = 640;
const H: usize = 480;

/// A still camera 0.6 m over the middle of the target, without noise; `extra` is
/// appended (tables).
fn scenario(extra: &str) -> Scenario {
    let text = format!(
        r#"
name = "t"
rate = 20.0
frames = 50
seed = 3
[render]
supersampling = 2
noise_sigma = 0.0
[motion]
kind = "hover"
centre = [0.1075, 0.1397, 0.6]
sway = [0.0, 0.0, 0.0]
tilt = 0.0
yaw = 0.0
yaw_sway = 0.0
{extra}
"#
    );
    Scenario::from_toml_str(&text, Path::new(".")).unwrap()
}

/// The scenario's first `n` frames.
fn frames(s: Scenario, n: usize) -> Vec<Vec<u8>> {
    let mut src = SynthSource::new(s).unwrap();
    (0..n)
        .map(|_| {
            let mut out = vec![0u8; src.frame_bytes()];
            src.next_frame(&mut out).unwrap();
            out
        })
        .collect()
}

/// Linear light of an output level (gamma 2.2).
fn lin(v: u8) -> f64 {
    (v as f64 / 255.0).powf(2.2)
}

/// The still frame of scenario `s`'s first pose with constant `gain` (or none).
fn still(s: &Scenario, gain: Option<RowGain>) -> Vec<u8> {
    let mut r = Renderer::new(s.camera.clone(), s.target.clone(), s.render).unwrap();
    let g = move |_row: usize| gain.unwrap_or(RowGain::UNIT);
    r.set_exposure(gain.is_some().then_some(&g as &dyn Fn(usize) -> RowGain));
    let mut out = vec![0u8; r.frame_bytes()];
    r.render_into(&s.pose(0), &Fault::None, 1, &mut out)
        .unwrap();
    out
}

/// Byte indices lit by the room only (black without ambient light) and bright
/// enough to measure a ratio on.
fn ambient_mask(s: &Scenario) -> Vec<usize> {
    let full = still(s, None);
    let emitted = still(
        s,
        Some(RowGain {
            ambient: 0.0,
            emitted: 1.0,
        }),
    );
    let mask: Vec<usize> = (0..full.len())
        .filter(|&i| emitted[i] == 0 && full[i] >= 40)
        .collect();
    assert!(mask.len() > 30_000, "{} room-lit values", mask.len());
    mask
}

fn ratio(a: &[u8], b: &[u8], idx: &[usize]) -> f64 {
    let (sa, sb) = idx
        .iter()
        .fold((0.0, 0.0), |(x, y), &i| (x + lin(a[i]), y + lin(b[i])));
    sa / sb
}

#[test]
fn no_exposure_table_gives_todays_bytes() {
    let plain = scenario("");
    assert!(plain.exposure.is_none());
    let want = frames(plain.clone(), 3);
    // Keys that change nothing are no table at all.
    let idle = scenario("[exposure]\nauto_step = 0.4\nflicker_depth = 0.3\ndim_floor = 0.5\n");
    assert!(idle.exposure.is_none());
    assert_eq!(frames(idle, 3), want);
    // Unit gains multiply every colour by exactly 1.
    let unit = still(&plain, Some(RowGain::UNIT));
    assert_eq!(unit, still(&plain, None));
    assert_eq!(unit, want[0]);
    // Through a rolling shutter too: the moving path gives the same bytes.
    let rolling = "[shutter]\nreadout = 0.03\nexposure = 0.004\n";
    let want = frames(scenario(rolling), 2);
    let idle = format!("{rolling}[exposure]\nflicker_hz = 100.0\n");
    assert_eq!(frames(scenario(&idle), 2), want);
}

#[test]
fn auto_exposure_steps_scale_the_room_light_and_hold() {
    let s = scenario("[exposure]\nauto_step = 0.4\nauto_rate = 0.2\n");
    let spec = s.exposure.clone().unwrap();
    let n = 30;
    let steps = spec.steps(s.seed, n as u64);
    assert!(steps.len() >= 2, "{steps:?}");
    let mask = ambient_mask(&s);
    let f = frames(s.clone(), n);
    let mut level = 1.0;
    for (k, frame) in f.iter().enumerate() {
        if let Some((_, l)) = steps.iter().find(|(at, _)| *at == k as u64) {
            level = *l;
        }
        let got = ratio(frame, &f[0], &mask);
        assert!(
            (got - level).abs() < 0.01 * level,
            "frame {k}: room light x{got:.4}, level {level:.4}"
        );
    }
}

/// Mean room-lit linear level of each row of `a` over that of `b`, for rows with
/// enough room-lit values.
fn row_ratios(a: &[u8], b: &[u8], mask: &[usize]) -> Vec<(usize, f64)> {
    let mut sums = vec![(0.0, 0.0, 0usize); H];
    for &i in mask {
        let r = i / (W * 3);
        sums[r].0 += lin(a[i]);
        sums[r].1 += lin(b[i]);
        sums[r].2 += 1;
    }
    sums.iter()
        .enumerate()
        .filter(|(_, s)| s.2 >= 150)
        .map(|(r, s)| (r, s.0 / s.1))
        .collect()
}

#[test]
fn flicker_through_a_rolling_shutter_bands_the_rows() {
    let (readout, f, depth) = (0.03, 100.0, 0.3);
    let shutter = |e: f64| format!("[shutter]\nreadout = {readout}\nexposure = {e}\n");
    let flicker = format!("[exposure]\nflicker_hz = {f}\nflicker_depth = {depth}\n");
    let mask = ambient_mask(&scenario(""));
    let reference = frames(scenario(&shutter(0.001)), 1).remove(0);
    let banded = frames(scenario(&(shutter(0.001) + &flicker)), 1).remove(0);
    let rows = row_ratios(&banded, &reference, &mask);
    assert!(rows.len() > 300, "{} rows measured", rows.len());
    // Row r is exposed at (r - (H - 1) / 2) readout / H: bands H / (f readout) =
    // 160 rows apart, the mean over the 1 ms window sinc(pi f e) as deep.
    let x = std::f64::consts::PI * f * 0.001;
    let amp = depth * x.sin() / x;
    let mut worst = 0.0f64;
    for &(r, got) in &rows {
        let t = (r as f64 - 0.5 * (H as f64 - 1.0)) * readout / H as f64;
        let want = 1.0 + amp * (std::f64::consts::TAU * f * t).cos();
        worst = worst.max((got - want).abs());
    }
    assert!(worst < 0.01, "row gain off the cosine by {worst:.4}");
    let span = rows.iter().map(|r| r.1).fold(f64::MAX, f64::min)
        ..rows.iter().map(|r| r.1).fold(f64::MIN, f64::max);
    assert!(span.start < 0.75 && span.end > 1.25, "{span:?}");
    // An exposure of one flicker period (10 ms) averages it out.
    let reference = frames(scenario(&shutter(0.01)), 1).remove(0);
    let flat = frames(scenario(&(shutter(0.01) + &flicker)), 1).remove(0);
    let rows = row_ratios(&flat, &reference, &mask);
    let worst = rows.iter().map(|r| (r.1 - 1.0).abs()).fold(0.0, f64::max);
    assert!(worst < 0.005, "banding left at 1/f exposure: {worst:.4}");
}

#[test]
fn dimming_lowers_the_targets_light_only() {
    // 2 per second from the start: 0.6 at frame 4 (0.2 s), floored at 0.3 by 0.35 s.
    let s = scenario("[exposure]\ndim_per_s = 2.0\ndim_floor = 0.3\n");
    let f = frames(s.clone(), 9);
    let full = still(&s, None);
    let emitted = still(
        &s,
        Some(RowGain {
            ambient: 0.0,
            emitted: 1.0,
        }),
    );
    assert_eq!(f[0], full, "no fade at t = 0");
    // Values mostly emitted and not clipped: the predicted dimmed value is the
    // room-lit part plus `dim` times the emitted part.
    let own: Vec<usize> = (0..full.len())
        .filter(|&i| full[i] < 245 && emitted[i] >= 60 && lin(emitted[i]) > 0.9 * lin(full[i]))
        .collect();
    assert!(own.len() > 5_000, "{} emitted values", own.len());
    for (frame, dim) in [(4, 0.6), (8, 0.3)] {
        let (mut got, mut want) = (0.0, 0.0);
        for &i in &own {
            let e = lin(emitted[i]);
            got += lin(f[frame][i]);
            want += lin(full[i]) - e + dim * e;
        }
        let r = got / want;
        assert!((r - 1.0).abs() < 0.01, "frame {frame}: {r:.4} of predicted");
    }
    // The floor and enclosure do not fade.
    let mask = ambient_mask(&s);
    let moved = mask.iter().filter(|&&i| f[8][i] != full[i]).count();
    assert!(moved * 1000 < mask.len(), "{moved} room-lit values changed");
}

fn error_of(table: &str) -> String {
    let text =
        format!("[motion]\nkind = \"hover\"\ncentre = [0.1, 0.14, 0.6]\n[exposure]\n{table}\n");
    match Scenario::from_toml_str(&text, Path::new(".")) {
        Ok(_) => panic!("accepted {table}"),
        Err(e @ (ScenarioError::Bad { .. } | ScenarioError::Parse(_))) => e.to_string(),
        Err(e) => panic!("{table}: unexpected {e}"),
    }
}

#[test]
fn bad_exposure_keys_are_errors_naming_the_key() {
    for (table, key) in [
        ("flicker_dept = 0.3", "flicker_dept"),
        ("flicker_depth = 1.5", "exposure.flicker_depth"),
        ("flicker_hz = -100.0", "exposure.flicker_hz"),
        ("flicker_hz = nan", "exposure.flicker_hz"),
        ("auto_step = \"big\"", "auto_step"),
        ("auto_step = 2.0", "exposure.auto_step"),
        ("auto_rate = 1.5", "exposure.auto_rate"),
        ("auto_rate = 0.00000001", "exposure.auto_rate"),
        ("dim_per_s = -0.1", "exposure.dim_per_s"),
        ("dim_floor = 1.2", "exposure.dim_floor"),
        ("backlight_flicker = 1", "backlight_flicker"),
        ("flicker_phase = inf", "exposure.flicker_phase"),
    ] {
        let e = error_of(table);
        assert!(e.contains(key), "{table}: {e}");
    }
    // Integers are numbers too.
    let text = "[motion]\nkind = \"hover\"\ncentre = [0.1, 0.14, 0.6]\n[exposure]\nflicker_hz = 100\nflicker_depth = 0.2\n";
    let s = Scenario::from_toml_str(text, Path::new(".")).unwrap();
    assert_eq!(s.exposure.unwrap().flicker_hz, 100.0);
}

#[test]
fn the_shipped_exposure_scenario_loads() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/exposure.toml");
    let s = Scenario::load(path).unwrap();
    let e = s.exposure.clone().unwrap();
    assert_eq!((s.frames, e.flicker_hz, e.dim_floor), (200, 100.0, 0.4));
    assert!(!e.backlight_flicker);
    assert!(s.shutter.readout_s > 0.0);
}
