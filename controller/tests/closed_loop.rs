//! Closed-loop flights in the tests' own world (tests/common): the controller must
//! meet the mission's figures against the truth of a plant it does not model exactly
//! (gusty wind, drag, attitude lag, a shuttling carrier, delayed noisy poses).

mod common;

use common::{rms, run, Scenario};
use controller::{ControllerConfig, EstimatorKind, Mode, PlanKind};
use nalgebra::Vector3;

fn hover_cfg() -> ControllerConfig {
    let mut cfg = ControllerConfig::default();
    cfg.plan.kind = PlanKind::Hover;
    cfg
}

fn start(cfg: &ControllerConfig) -> Vector3<f64> {
    cfg.plan.setpoint + Vector3::new(0.03, -0.02, 0.02)
}

#[test]
fn hover_rms_within_5mm_with_gusts_at_50_and_100ms() {
    for latency in [0.05, 0.10] {
        let cfg = hover_cfg();
        let sc = Scenario {
            latency_s: latency,
            ..Scenario::default()
        };
        let (rec, _, _) = run(cfg, sc, start(&cfg), 40.0);
        let r = rms(&rec, 10.0, 40.0);
        println!(
            "hover latency {latency} s: RMS x {:.2} y {:.2} z {:.2} mm",
            r.x * 1e3,
            r.y * 1e3,
            r.z * 1e3
        );
        assert!(r.max() < 0.005, "RMS {r}");
        assert_eq!(rec.final_mode, Some(Mode::Hover));
    }
}

#[test]
fn kalman_beats_butterworth_baseline_in_hover() {
    let sc = Scenario {
        latency_s: 0.1,
        ..Scenario::default()
    };
    let kal = hover_cfg();
    let mut but = hover_cfg();
    but.estimator.kind = EstimatorKind::Butterworth;
    // The baseline needs softer gains to be stable at all with its lag.
    but.control.kp_xy = 1.5;
    but.control.kd_xy = 1.5;
    but.control.kp_z = 1.5;
    but.control.kd_z = 1.5;
    let (rk, _, _) = run(kal, sc, start(&kal), 40.0);
    let (rb, _, _) = run(but, sc, start(&but), 40.0);
    let (ek, eb) = (rms(&rk, 10.0, 40.0), rms(&rb, 10.0, 40.0));
    println!(
        "hover 100 ms: kalman RMS {:.2?} mm, butterworth RMS {:.2?} mm",
        ek * 1e3,
        eb * 1e3
    );
    assert!(ek.norm() * 3.0 < eb.norm());
}

fn touchdown_error(cfg: ControllerConfig, sc: Scenario) -> f64 {
    let (rec, _, plant) = run(cfg, sc, start(&cfg), 40.0);
    let td = rec.touchdown.expect("touched down");
    let err = (td - cfg.plan.setpoint).xy().norm();
    assert_eq!(rec.final_mode, Some(Mode::Idle), "disarmed after touchdown");
    assert!(plant.landed);
    err
}

#[test]
fn static_touchdown_within_1cm_at_50_and_100ms() {
    for latency in [0.05, 0.10] {
        let cfg = ControllerConfig::default();
        let sc = Scenario {
            latency_s: latency,
            seed: 7,
            ..Scenario::default()
        };
        let e = touchdown_error(cfg, sc);
        println!("static touchdown, latency {latency} s: {:.2} mm", e * 1e3);
        assert!(e < 0.01);
    }
}

#[test]
fn moving_touchdown_within_2cm_at_50_and_100ms() {
    for latency in [0.05, 0.10] {
        let mut cfg = ControllerConfig::default();
        cfg.plan.surface_height = 0.45;
        let sc = Scenario {
            latency_s: latency,
            carrier_speed: 0.3,
            carrier_half_period_s: 4.0,
            seed: 11,
            ..Scenario::default()
        };
        let e = touchdown_error(cfg, sc);
        println!("moving touchdown, latency {latency} s: {:.2} mm", e * 1e3);
        assert!(e < 0.02);
    }
}

/// Every 10th pose 0.36 m off must cost exactly what losing those poses costs: the
/// same flight with those frames dropped is the truth to compare with.
#[test]
fn faulted_frames_do_not_yank() {
    let cfg = hover_cfg();
    let dropped = Scenario {
        latency_s: 0.1,
        drop_every: 10,
        ..Scenario::default()
    };
    let faulty = Scenario {
        drop_every: 0,
        fault_every: 10,
        ..dropped
    };
    let (rd, _, _) = run(cfg, dropped, start(&cfg), 30.0);
    let (rf, ctl, _) = run(cfg, faulty, start(&cfg), 30.0);
    let (ed, ef) = (rms(&rd, 10.0, 30.0), rms(&rf, 10.0, 30.0));
    println!(
        "hover, every 10th pose 0.36 m off: RMS {:.2?} mm (dropped instead {:.2?}), max tilt {:.2} deg ({:.2})",
        ef * 1e3,
        ed * 1e3,
        rf.max_tilt_cmd.to_degrees(),
        rd.max_tilt_cmd.to_degrees()
    );
    assert!((ef - ed).norm() < 1e-4, "faults moved the vehicle");
    assert!((rf.max_tilt_cmd - rd.max_tilt_cmd).abs() < 0.1f64.to_radians());
    assert!(ctl.telemetry().gated >= 55);
}

#[test]
fn target_lost_mid_descent_holds_then_climbs_never_descends() {
    let mut cfg = ControllerConfig::default();
    cfg.plan.hover_s = 2.0;
    let lost_at = 3.0;
    let sc = Scenario {
        latency_s: 0.1,
        blackout: Some((lost_at, 1e9)),
        ..Scenario::default()
    };
    let (rec, _, _) = run(cfg, sc, start(&cfg), 12.0);
    assert!(rec
        .samples
        .iter()
        .any(|s| s.0 < lost_at && s.3 == Mode::Descend));
    // Height at the moment the last pose was captured, and everything after.
    let z0 = rec.samples.iter().rfind(|s| s.0 <= lost_at).unwrap().1.z;
    let after: Vec<_> = rec.samples.iter().filter(|s| s.0 > lost_at).collect();
    let min_z = after.iter().map(|s| s.1.z).fold(f64::INFINITY, f64::min);
    let hold_at = after.iter().position(|s| s.3 == Mode::Hold).expect("held");
    let z_hold = after[hold_at].1.z;
    let min_blind = after[hold_at..]
        .iter()
        .map(|s| s.1.z)
        .fold(f64::INFINITY, f64::min);
    println!(
        "lost at {lost_at} s, z {z0:.3}: at Hold {z_hold:.3}, lowest blind {min_blind:.3}, lowest {min_z:.3}, final {:.3} m",
        after.last().unwrap().1.z
    );
    // The ramp stops with the first missing pose (0.17 s at 0.15 m/s) and the
    // vehicle stops within a few cm; once blind it does not sink.
    assert!(z0 - min_z < 0.045);
    assert!(z_hold - min_blind < 0.01);
    assert_eq!(after.last().unwrap().3, Mode::Climb);
    assert!(after.last().unwrap().1.z > z0 + 0.5, "climbed");
}

#[test]
fn reacquire_after_blackout_returns_to_descent_and_lands() {
    let mut cfg = ControllerConfig::default();
    cfg.plan.hover_s = 2.0;
    let sc = Scenario {
        latency_s: 0.05,
        blackout: Some((4.0, 7.0)),
        ..Scenario::default()
    };
    let (rec, _, _) = run(cfg, sc, start(&cfg), 40.0);
    assert!(rec.samples.iter().any(|s| s.3 == Mode::Climb));
    let td = rec.touchdown.expect("landed after reacquiring");
    assert!((td - cfg.plan.setpoint).xy().norm() < 0.01);
}
