//! No input makes the world panic or produce non-finite outputs: absurd setpoints
//! (NaN, inf, huge thrust, non-unit or zero quaternions), absurd time steps, mutated
//! config values.
use nalgebra::{Quaternion, UnitQuaternion};
use proptest::prelude::*;
use vehicle_sim::{AttitudeTarget, World, WorldConfig};

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(1e300),
        Just(-1e300),
        -1e3..1e3f64,
        any::<f64>(),
    ]
}

fn all_finite(w: &World) -> bool {
    let c = w.camera_in_target();
    let v = w.vehicle_in_world();
    c.translation
        .vector
        .iter()
        .chain(c.rotation.coords.iter())
        .all(|x| x.is_finite())
        && v.translation
            .vector
            .iter()
            .chain(v.rotation.coords.iter())
            .all(|x| x.is_finite())
        && w.camera_velocity_in_target().iter().all(|x| x.is_finite())
        && w.motor_speeds().iter().all(|x| x.is_finite() && *x >= 0.0)
        && w.time_s().is_finite()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn absurd_setpoints_and_steps_never_break_the_world(
        q in prop::array::uniform4(wild()),
        thrust in wild(),
        t in wild(),
        dts in prop::collection::vec(prop_oneof![wild(), 0.0..0.05f64], 1..8),
    ) {
        let mut w = World::new(WorldConfig::default()).unwrap();
        let attitude = UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3]));
        let accepted = w.set_target(AttitudeTarget { attitude, thrust_n: thrust }, t);
        let n = Quaternion::new(q[0], q[1], q[2], q[3]).norm();
        if !(thrust.is_finite() && t.is_finite() && n.is_finite() && n > 1e-9) {
            prop_assert!(!accepted);
        }
        for dt in dts {
            w.step(dt);
            prop_assert!(all_finite(&w));
        }
    }

    #[test]
    fn mutated_configs_are_refused_or_simulate_finitely(
        field in 0usize..8,
        value in wild(),
    ) {
        let mut c = WorldConfig::default();
        match field {
            0 => c.vehicle.mass_kg = value,
            1 => c.vehicle.inertia_diag.x = value,
            2 => c.vehicle.motor_constant = value,
            3 => c.carrier.speed_mps = value,
            4 => c.wind.gust_sigma_mps = value.abs().min(5.0),
            5 => c.initial.camera_in_target_m.z = value,
            6 => c.autopilot.rate_p.x = value.abs().min(1.0),
            _ => c.max_substep_s = value,
        }
        if let Ok(mut w) = World::new(c) {
            for _ in 0..20 {
                w.step(0.05);
            }
            prop_assert!(all_finite(&w));
        }
    }
}
