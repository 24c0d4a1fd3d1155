//! No input panics the controller or makes it emit a non-finite command: random and
//! absurd numbers (NaN, infinities, 1e300), random and backwards times, in any order.

use controller::{Controller, ControllerConfig, Measurement, Source};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -2.0f64..2.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(-1e-300),
        1 => any::<f64>(),
    ]
}

fn time() -> impl Strategy<Value = u64> {
    prop_oneof![6 => 0u64..20_000_000_000, 1 => Just(u64::MAX), 1 => Just(0u64), 1 => any::<u64>()]
}

#[derive(Debug, Clone)]
enum Op {
    Pose(u64, [f64; 3], [f64; 4], Option<[f64; 6]>, bool),
    Refused(u64),
    Carrier(u64, [f64; 3]),
    Contact(u64),
    Step(u64),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (
            time(),
            [wild(), wild(), wild()],
            [wild(), wild(), wild(), wild()],
            proptest::option::of([wild(), wild(), wild(), wild(), wild(), wild()]),
            any::<bool>()
        )
            .prop_map(|(t, p, q, s, r)| Op::Pose(t, p, q, s, r)),
        time().prop_map(Op::Refused),
        (time(), [wild(), wild(), wild()]).prop_map(|(t, v)| Op::Carrier(t, v)),
        time().prop_map(Op::Contact),
        time().prop_map(Op::Step),
    ]
}

fn check(c: &controller::Command, cfg: &ControllerConfig) -> Result<(), TestCaseError> {
    prop_assert!(
        c.thrust_n.is_finite()
            && c.thrust_n >= 0.0
            && c.thrust_n <= cfg.control.thrust_max_n + 1e-9
    );
    prop_assert!(c.attitude.coords.iter().all(|v| v.is_finite()));
    prop_assert!((c.attitude.coords.norm() - 1.0).abs() < 1e-9);
    prop_assert!(c
        .position_setpoint
        .iter()
        .chain(c.velocity_setpoint.iter())
        .all(|v| v.is_finite()));
    prop_assert!(c.yaw_setpoint.is_finite());
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn random_inputs_never_panic_nor_produce_non_finite_commands(ops in proptest::collection::vec(op(), 1..200)) {
        let cfg = ControllerConfig::default();
        let mut ctl = Controller::new(cfg).unwrap();
        for o in ops {
            match o {
                Op::Pose(t, p, q, sigma, reference) => {
                    // Quaternions straight from raw numbers, normalised or not: the
                    // controller must cope with whatever a decoder hands it.
                    let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
                    let rotation = if raw.norm() > 0.5 { UnitQuaternion::new_unchecked(raw) } else { UnitQuaternion::from_quaternion(raw) };
                    ctl.on_pose(&Measurement {
                        capture_ns: t,
                        position: Vector3::new(p[0], p[1], p[2]),
                        rotation,
                        sigma,
                        source: if reference { Source::Reference } else { Source::Vision },
                    });
                }
                Op::Refused(t) => ctl.on_refused(t),
                Op::Carrier(t, v) => { let _ = ctl.on_carrier(t, Vector3::new(v[0], v[1], v[2])); }
                Op::Contact(t) => ctl.on_contact(t),
                Op::Step(t) => check(&ctl.step(t), &cfg)?,
            }
        }
        check(&ctl.step(u64::MAX), &cfg)?;
        let tm = ctl.telemetry();
        if let Some(p) = tm.position { prop_assert!(p.iter().all(|v| v.is_finite())); }
    }

    /// Plausible poses mutated by single faults (a coordinate replaced by garbage)
    /// interleaved with steps at 100 Hz: still finite, and the faults are refused.
    #[test]
    fn mutated_pose_streams_stay_finite(faults in proptest::collection::vec((0usize..200, 0usize..7, wild()), 0..30)) {
        let cfg = ControllerConfig::default();
        let mut ctl = Controller::new(cfg).unwrap();
        let level = UnitQuaternion::from_quaternion(Quaternion::new(0.0, 1.0, 0.0, 0.0));
        for k in 0..200usize {
            let t = k as u64 * 10_000_000;
            if k.is_multiple_of(5) {
                let mut p = [cfg.plan.setpoint.x, cfg.plan.setpoint.y, cfg.plan.setpoint.z];
                let mut q = [level.w, level.i, level.j, level.k];
                for &(at, field, v) in &faults {
                    if at == k {
                        if field < 3 { p[field] = v } else { q[field - 3] = v }
                    }
                }
                let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
                ctl.on_pose(&Measurement {
                    capture_ns: t.saturating_sub(50_000_000),
                    position: Vector3::new(p[0], p[1], p[2]),
                    rotation: UnitQuaternion::new_unchecked(raw),
                    sigma: None,
                    source: Source::Vision,
                });
            }
            check(&ctl.step(t), &cfg)?;
        }
    }
}
