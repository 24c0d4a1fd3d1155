//! Rolling shutter and motion blur against what they mean: a global shutter is the
//! still frame, a rolling frame's rows are the still frames of their own times (the
//! conventions' row timing), an exposure smears along the motion and only then, and
//! bad shutters or poses are errors, not panics. Noise is off where pixels are
//! compared across renders, so the comparisons are exact and deterministic.

mod render_support;

use capture::render::shutter::MAX_SUB_EXPOSURES;
use capture::render::{Fault, RenderError, RenderSettings, Renderer, Shutter};
use estimator::{Camera, Pose, RgbImage, Target};
use nalgebra::Vector3;
use render_support::{light_window, red_centroid};

const W: usize = 640;
const H: usize = 480;

fn renderer(noise_sigma: f64) -> Renderer {
    let settings = RenderSettings {
        supersampling: 2,
        noise_sigma,
        ..RenderSettings::default()
    };
    Renderer::new(Camera::default_eyecam(), Target::default_thesis(), settings).unwrap()
}

/// A level camera 0.5 m over the target translating along X at `vx` m/s and turning
/// at `yaw_rate` rad/s; `t` is the offset from the frame's time.
fn moving(vx: f64, yaw_rate: f64) -> impl Fn(f64) -> Pose + Sync {
    move |t| {
        Pose::from_rpy(
            Vector3::new(0.1 + vx * t, 0.14, 0.5),
            0.0,
            0.0,
            yaw_rate * t,
        )
    }
}

fn still(r: &mut Renderer, pose: &Pose, fault: &Fault, seed: u64) -> Vec<u8> {
    let mut out = vec![0u8; r.frame_bytes()];
    r.render_into(pose, fault, seed, &mut out).unwrap();
    out
}

fn moving_frame(
    r: &mut Renderer,
    pose_at: &(dyn Fn(f64) -> Pose + Sync),
    shutter: Shutter,
    fault: &Fault,
) -> Vec<u8> {
    let mut out = vec![0u8; r.frame_bytes()];
    r.render_moving_into(pose_at, &shutter, fault, 7, &mut out)
        .unwrap();
    out
}

/// Mean absolute difference over rows `rows` of two frames, levels.
fn band_difference(a: &[u8], b: &[u8], rows: std::ops::Range<usize>) -> f64 {
    let span = rows.start * W * 3..rows.end * W * 3;
    let n = span.len() as f64;
    a[span.clone()]
        .iter()
        .zip(&b[span])
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / n
}

/// Energy of the differences between neighbours along X and along Y (grey levels).
fn gradient_energy(f: &[u8]) -> (f64, f64) {
    let grey = |u: usize, v: usize| {
        let i = 3 * (v * W + u);
        f[i] as f64 + f[i + 1] as f64 + f[i + 2] as f64
    };
    let (mut ex, mut ey) = (0.0, 0.0);
    for v in 0..H - 1 {
        for u in 0..W - 1 {
            ex += (grey(u + 1, v) - grey(u, v)).powi(2);
            ey += (grey(u, v + 1) - grey(u, v)).powi(2);
        }
    }
    (ex, ey)
}

#[test]
fn a_global_shutter_gives_the_still_frame_bytes() {
    // With noise on: the noise must be the same draws as well.
    let mut r = renderer(2.92);
    let pose_at = moving(0.4, 0.5);
    let faults = [
        Fault::None,
        Fault::Snow {
            density: 0.05,
            sigma: 10.0,
        },
        Fault::Tint {
            gain: [1.2, 0.9, 0.8],
        },
        Fault::Black,
    ];
    for fault in faults {
        let want = still(&mut r, &pose_at(0.0), &fault, 7);
        let got = moving_frame(&mut r, &pose_at, Shutter::GLOBAL, &fault);
        assert!(want == got, "{fault:?}");
    }
    // A camera that does not move renders the same through any shutter: the rows'
    // own corners and times (the rolling path) change nothing then.
    let pose = pose_at(0.0);
    let want = still(&mut r, &pose, &Fault::None, 7);
    for shutter in [Shutter::new(0.030, 0.004), Shutter::new(0.0, 0.02)] {
        let shutter = shutter.unwrap();
        let got = moving_frame(&mut r, &|_| pose, shutter, &Fault::None);
        assert!(want == got, "{shutter:?}");
    }
}

#[test]
fn rolling_rows_are_the_still_frames_of_their_own_times() {
    // 0.5 m/s at 0.5 m: the top and bottom rows, 15 ms either side of the frame's
    // time, see the target about 8 px away from where the middle row does.
    let mut r = renderer(0.0);
    let pose_at = moving(0.5, 0.0);
    let shutter = Shutter::new(0.030, 0.0).unwrap();
    let rolling = moving_frame(&mut r, &pose_at, shutter, &Fault::None);
    let middle = still(&mut r, &pose_at(0.0), &Fault::None, 7);
    for rows in [0..48, 216..264, 432..480] {
        let centre = 0.5 * (rows.start + rows.end - 1) as f64;
        let own = still(
            &mut r,
            &pose_at(shutter.row_offset_s(centre, H)),
            &Fault::None,
            7,
        );
        let (d_own, d_middle) = (
            band_difference(&rolling, &own, rows.clone()),
            band_difference(&rolling, &middle, rows.clone()),
        );
        println!("rows {rows:?}: {d_own:.3} levels from its own time, {d_middle:.3} from t");
        if rows.start == 216 {
            assert!(d_middle < 0.5 && d_own < 0.5, "{rows:?}");
        } else {
            assert!(d_own * 5.0 < d_middle, "{rows:?}: {d_own} vs {d_middle}");
        }
    }
}

#[test]
fn lights_sit_where_the_pose_of_their_row_puts_them() {
    let mut r = renderer(0.0);
    let cam = Camera::default_eyecam();
    let target = Target::default_thesis();
    let pose_at = moving(0.5, 0.3);
    let shutter = Shutter::new(0.030, 0.0).unwrap();
    let frame = moving_frame(&mut r, &pose_at, shutter, &Fault::None);
    let img = RgbImage::new(W, H, 3 * W, &frame).unwrap();
    let mut seen = 0;
    for light in 0..5 {
        // The row that sees the light is exposed when the light projects onto it.
        let mut t = 0.0;
        for _ in 0..5 {
            let Some((c, _)) = light_window(&cam, &target, &pose_at(t), light) else {
                break;
            };
            t = shutter.row_offset_s(c.y, H);
        }
        let (Some((want, win)), Some((at_t, _))) = (
            light_window(&cam, &target, &pose_at(t), light),
            light_window(&cam, &target, &pose_at(0.0), light),
        ) else {
            continue;
        };
        let got = red_centroid(&img, want, win).expect("a red light");
        let (err, shift) = ((got - want).norm(), (at_t - want).norm());
        println!("light {light}: {err:.3} px from its row's pose, {shift:.2} px from t's");
        assert!(err < 0.2, "light {light}: {err} px");
        if t.abs() > 0.005 {
            assert!(shift > 4.0 * err.max(0.1), "light {light}: {shift} px");
        }
        seen += 1;
    }
    assert!(seen >= 4, "{seen} lights in view");
}

#[test]
fn an_exposure_smears_along_the_motion_and_only_when_moving() {
    let mut r = renderer(0.0);
    let pose_at = moving(0.5, 0.0);
    let sharp = still(&mut r, &pose_at(0.0), &Fault::None, 7);
    // 16 ms at 0.5 m/s and 0.5 m: an 8 px smear along X.
    let exposed = Shutter::new(0.0, 0.016).unwrap();
    let smeared = moving_frame(&mut r, &pose_at, exposed, &Fault::None);
    let (sx, sy) = gradient_energy(&sharp);
    let (bx, by) = gradient_energy(&smeared);
    let (along, across) = (bx / sx, by / sy);
    println!("gradient energy kept: {along:.3} along the motion, {across:.3} across");
    assert!(along < 0.6, "{along}");
    assert!(along < 0.8 * across, "{along} vs {across}");
    // Still camera: the same exposure changes nothing.
    let pose = pose_at(0.0);
    assert!(moving_frame(&mut r, &|_| pose, exposed, &Fault::None) == sharp);
    // A rolling, exposed frame of the moving camera: both effects, finite output.
    let both = Shutter::new(0.030, 0.004).unwrap();
    let f = moving_frame(&mut r, &pose_at, both, &Fault::None);
    assert!(f != sharp && f != smeared);
}

#[test]
fn sub_exposures_follow_the_image_motion() {
    let cam = Camera::default_eyecam();
    let s = Shutter::new(0.030, 0.004).unwrap();
    let pose = moving(0.0, 0.0)(0.0);
    assert_eq!(s.sub_exposures(&cam, &|_| pose), 1);
    assert_eq!(
        Shutter::new(0.030, 0.0)
            .unwrap()
            .sub_exposures(&cam, &moving(0.4, 0.5)),
        1
    );
    // 0.4 m/s at 0.5 m for 4 ms: 1.7 px at f = 525 px, so 7 instants of 0.25 px.
    let k = s.sub_exposures(&cam, &moving(0.4, 0.0));
    assert!((7..=9).contains(&k), "{k}");
    // 30 degrees/s: 0.002 rad in 4 ms, about 0.8 px at the corners.
    let k = s.sub_exposures(&cam, &moving(0.0, 30f64.to_radians()));
    assert!((3..=5).contains(&k), "{k}");
    assert_eq!(s.sub_exposures(&cam, &moving(20.0, 0.0)), MAX_SUB_EXPOSURES);
    let nan = Pose::from_rpy(Vector3::new(f64::NAN, 0.0, 0.5), 0.0, 0.0, 0.0);
    assert_eq!(s.sub_exposures(&cam, &|_| nan), MAX_SUB_EXPOSURES);
}

#[test]
fn bad_shutters_and_poses_are_errors() {
    let mut r = renderer(0.0);
    let mut out = vec![0u8; r.frame_bytes()];
    let bad = Shutter {
        readout_s: 0.5,
        exposure_s: 0.0,
    };
    let e = r
        .render_moving_into(&moving(0.1, 0.0), &bad, &Fault::None, 1, &mut out)
        .unwrap_err();
    assert!(
        matches!(e, RenderError::Shutter { key: "readout", .. }),
        "{e}"
    );
    // Sinking 1 m/s from 5 mm: the bottom rows would see it under the target top.
    let sinking = |t: f64| Pose::from_rpy(Vector3::new(0.1, 0.14, 0.005 - t), 0.0, 0.0, 0.0);
    let rolling = Shutter::new(0.030, 0.004).unwrap();
    let e = r
        .render_moving_into(&sinking, &rolling, &Fault::None, 1, &mut out)
        .unwrap_err();
    assert!(matches!(e, RenderError::Pose(_)), "{e}");
    let mut short = vec![0u8; 10];
    let e = r
        .render_moving_into(&moving(0.1, 0.0), &rolling, &Fault::None, 1, &mut short)
        .unwrap_err();
    assert!(matches!(e, RenderError::Buffer { .. }), "{e}");
}
