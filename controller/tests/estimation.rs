//! The estimators against closed forms: constant-velocity and constant-acceleration
//! truths seen through delayed, noisy 20 Hz poses; an unmodelled constant
//! acceleration; outliers; malformed and mistimed stamps.

use controller::state::{
    ButterworthVelocity, KalmanParams, LatencyKalman, PositionFix, VelocityEstimator,
};
use controller::Fusion;
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const LATENCY_NS: u64 = 100_000_000;
const FRAME_NS: u64 = 50_000_000;
const STEP_NS: u64 = 10_000_000;
const NOISE: f64 = 0.0002;

/// Tuned for a smooth truth (the tests' truths have no gusts): low process noise, so
/// the comparison is about latency compensation, not about noise.
fn kalman() -> LatencyKalman {
    LatencyKalman::new(KalmanParams {
        accel_noise: 1e-6,
        disturbance_noise: [1e-3; 3],
        gate_chi2: 16.3,
        gate_restart_after: 5,
        restart_consistency_m: 0.05,
        history_s: 0.5,
        max_future_s: 0.5,
        initial_velocity_sigma: 0.5,
        initial_disturbance_sigma: 1.0,
    })
}

fn fix(t: u64, p: Vector3<f64>) -> PositionFix {
    PositionFix {
        capture_ns: t,
        position: p,
        sigma: Vector3::repeat(0.0003),
    }
}

/// Drives an estimator with the truth `p(t)` (commanded acceleration `u`, truth
/// acceleration `u + d`), poses captured every 50 ms and delivered 100 ms later.
/// Returns (position error, velocity error) at `now` right after each delivery,
/// for deliveries after `settle_s`.
fn drive(
    est: &mut dyn VelocityEstimator,
    p0: Vector3<f64>,
    v0: Vector3<f64>,
    u: Vector3<f64>,
    d: Vector3<f64>,
    settle_s: f64,
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let a = u + d;
    let truth = |t: u64| {
        let s = t as f64 * 1e-9;
        (p0 + v0 * s + 0.5 * a * s * s, v0 + a * s)
    };
    let mut rng = StdRng::seed_from_u64(3);
    let n = Normal::new(0.0, NOISE).unwrap();
    let mut out = Vec::new();
    let mut now = 0;
    while now < 6_000_000_000 {
        est.record_acceleration(now, u);
        if now >= LATENCY_NS && (now - LATENCY_NS).is_multiple_of(FRAME_NS) {
            let cap = now - LATENCY_NS;
            let noise = Vector3::from_fn(|_, _| n.sample(&mut rng));
            est.fuse(&fix(cap, truth(cap).0 + noise));
            if now as f64 * 1e-9 > settle_s {
                let e = est.estimate(now).unwrap();
                let (p, v) = truth(now);
                out.push((e.position - p, e.velocity - v));
            }
        }
        now += STEP_NS;
    }
    out
}

fn rms(errs: &[(Vector3<f64>, Vector3<f64>)], vel: bool) -> f64 {
    let s: f64 = errs
        .iter()
        .map(|(p, v)| {
            if vel {
                v.norm_squared()
            } else {
                p.norm_squared()
            }
        })
        .sum();
    (s / errs.len() as f64).sqrt()
}

fn mean(errs: &[(Vector3<f64>, Vector3<f64>)], vel: bool) -> Vector3<f64> {
    errs.iter()
        .map(|(p, v)| if vel { *v } else { *p })
        .sum::<Vector3<f64>>()
        / errs.len() as f64
}

/// Constant velocity, no commands: the compensated estimate converges to the truth at
/// `now`; the baseline's position is the 100 ms old capture, i.e. lags by v * 0.1 s
/// exactly (closed form), and its velocity is right only because nothing changes.
#[test]
fn constant_velocity_kalman_converges_baseline_lags_by_latency() {
    let v0 = Vector3::new(0.3, -0.2, -0.15);
    let p0 = Vector3::new(0.1, 0.05, 0.9);
    let ek = drive(
        &mut kalman(),
        p0,
        v0,
        Vector3::zeros(),
        Vector3::zeros(),
        2.0,
    );
    let mut bw = ButterworthVelocity::new(3.0, 20.0);
    let eb = drive(&mut bw, p0, v0, Vector3::zeros(), Vector3::zeros(), 2.0);
    println!(
        "constant velocity: kalman pos {:.3} mm vel {:.2} mm/s; butterworth pos {:.2} mm vel {:.2} mm/s",
        rms(&ek, false) * 1e3,
        rms(&ek, true) * 1e3,
        rms(&eb, false) * 1e3,
        rms(&eb, true) * 1e3
    );
    assert!(rms(&ek, false) < 0.0006);
    assert!(rms(&ek, true) < 0.004);
    let lag = -v0 * (LATENCY_NS as f64 * 1e-9);
    assert!((mean(&eb, false) - lag).norm() < 0.0003);
    assert!(rms(&ek, false) * 20.0 < rms(&eb, false));
}

/// Constant commanded acceleration: the compensated velocity has no lag; the
/// baseline's velocity lags by a * (latency + half a frame for the difference +
/// the Butterworth's DC group delay sqrt(2) / (2 pi fc)), the analogue closed form.
#[test]
fn constant_acceleration_kalman_has_no_lag_baseline_lags_by_group_delay() {
    let a = Vector3::new(0.2, -0.1, 0.05);
    let ek = drive(
        &mut kalman(),
        Vector3::zeros(),
        Vector3::zeros(),
        a,
        Vector3::zeros(),
        2.0,
    );
    let fc = 3.0;
    let mut bw = ButterworthVelocity::new(fc, 20.0);
    let eb = drive(
        &mut bw,
        Vector3::zeros(),
        Vector3::zeros(),
        a,
        Vector3::zeros(),
        2.0,
    );
    let tau = LATENCY_NS as f64 * 1e-9
        + 0.5 * FRAME_NS as f64 * 1e-9
        + std::f64::consts::SQRT_2 / (2.0 * std::f64::consts::PI * fc);
    let lag = mean(&eb, true);
    println!("constant acceleration: kalman vel rms {:.2} mm/s; butterworth lag {:.1?} mm/s, closed form {:.1?}", rms(&ek, true) * 1e3, lag * 1e3, -a * tau * 1e3);
    assert!(rms(&ek, true) < 0.004);
    assert!(rms(&ek, true) * 5.0 < lag.norm());
    assert!((lag + a * tau).norm() < 0.15 * (a * tau).norm());
}

/// An unmodelled constant acceleration (wind): the disturbance state converges to
/// it and the position at `now` stays right.
#[test]
fn unmodelled_acceleration_is_absorbed_by_the_disturbance_state() {
    let d = Vector3::new(0.4, -0.3, 0.1);
    let mut k = kalman();
    let e = drive(
        &mut k,
        Vector3::zeros(),
        Vector3::zeros(),
        Vector3::new(0.1, 0.0, 0.0),
        d,
        3.0,
    );
    let est = k.estimate(6_000_000_000).unwrap();
    println!(
        "disturbance {:.3?} (truth {:.3?}), pos rms {:.3} mm",
        est.disturbance,
        d,
        rms(&e, false) * 1e3
    );
    assert!((est.disturbance - d).norm() < 0.05);
    assert!(rms(&e, false) < 0.001);
}

/// A single outlier is gated and moves nothing; a consistent new position (after
/// `gate_restart_after` refusals) restarts the filter there.
#[test]
fn outliers_are_gated_and_a_consistent_jump_restarts() {
    let mut k = kalman();
    let p = Vector3::new(0.1, 0.1, 0.9);
    let mut t = 0;
    for _ in 0..40 {
        k.record_acceleration(t, Vector3::zeros());
        k.fuse(&fix(t, p));
        t += FRAME_NS;
    }
    let before = k.estimate(t).unwrap().position;
    let r = k.fuse(&fix(t, p + Vector3::new(0.05, 0.0, 0.0)));
    assert!(matches!(r.fusion, Fusion::Gated { .. }));
    assert!((k.estimate(t).unwrap().position - before).norm() < 1e-4);
    let moved = p + Vector3::new(0.2, 0.0, 0.0);
    let mut last = Fusion::None;
    for _ in 0..5 {
        t += FRAME_NS;
        last = k.fuse(&fix(t, moved)).fusion;
    }
    assert_eq!(last, Fusion::Initialised);
    assert!((k.estimate(t).unwrap().position - moved).norm() < 1e-9);
}

#[test]
fn mistimed_and_malformed_fixes_are_refused() {
    let mut k = kalman();
    k.record_acceleration(1_000_000_000, Vector3::zeros());
    assert_eq!(
        k.fuse(&fix(1_000_000_000, Vector3::zeros())).fusion,
        Fusion::Initialised
    );
    assert_eq!(
        k.fuse(&fix(900_000_000, Vector3::zeros())).fusion,
        Fusion::Stale
    );
    assert_eq!(
        k.fuse(&fix(u64::MAX, Vector3::zeros())).fusion,
        Fusion::Future
    );
    let mut bad = fix(1_050_000_000, Vector3::new(f64::NAN, 0.0, 0.0));
    assert_eq!(k.fuse(&bad).fusion, Fusion::Malformed);
    bad.position = Vector3::zeros();
    bad.sigma = Vector3::new(0.0, 1.0, 1.0);
    assert_eq!(k.fuse(&bad).fusion, Fusion::Malformed);
    // Seconds without a pose: dead reckoning, finite. An hour: forgotten, and the
    // next pose starts afresh.
    let e = k.estimate(10_000_000_000).unwrap();
    assert!(e
        .position
        .iter()
        .chain(e.velocity.iter())
        .all(|v| v.is_finite()));
    assert!(k.estimate(3_600_000_000_000).is_none());
    assert_eq!(
        k.fuse(&fix(3_600_000_000_000, Vector3::zeros())).fusion,
        Fusion::Initialised
    );
}
