//! Vehicle physics against closed forms: hover speed, free fall, motor lag, tilted
//! thrust, ground effect, torque-free rigid-body invariants.
mod common;
use common::{fly, ideal_config, roll_of};
use nalgebra::{UnitQuaternion, Vector3};
use vehicle_sim::motor::Motors;
use vehicle_sim::rigid_body::{rk4_step, BodyState, Wrench};
use vehicle_sim::{AttitudeTarget, QuadrotorParams, World, GRAVITY};

fn hover(thrust_n: f64) -> impl FnMut(f64) -> AttitudeTarget {
    move |_| AttitudeTarget {
        attitude: UnitQuaternion::identity(),
        thrust_n,
    }
}

#[test]
fn hover_thrust_holds_altitude_at_the_hover_rotor_speed() {
    let mut c = ideal_config();
    c.vehicle.rotor_drag_coefficient = QuadrotorParams::default().rotor_drag_coefficient;
    let mut w = World::new(c).unwrap();
    let z0 = w.vehicle_in_world().translation.z;
    fly(&mut w, 5.0, 0.01, hover(2.0 * GRAVITY));
    let expected = (2.0 * GRAVITY / (4.0 * 8.54858e-06)).sqrt();
    for s in w.motor_speeds() {
        assert!((s - expected).abs() < 1e-6 * expected, "{s} vs {expected}");
    }
    assert!((w.vehicle_in_world().translation.z - z0).abs() < 1e-6);
    assert!(w.vehicle_velocity_world().norm() < 1e-6);
}

#[test]
fn free_fall_with_motors_off_follows_half_g_t_squared() {
    let mut c = ideal_config();
    c.initial.motors_spinning = false;
    c.initial.camera_in_target_m.z = 5.0;
    let mut w = World::new(c).unwrap();
    let z0 = w.vehicle_in_world().translation.z;
    fly(&mut w, 0.5, 0.001, hover(0.0));
    let t = w.time_s();
    let z = w.vehicle_in_world().translation.z;
    assert!((z - (z0 - GRAVITY * t * t / 2.0)).abs() < 1e-6, "z {z}");
    assert!((w.vehicle_velocity_world().z + GRAVITY * t).abs() < 1e-6);
    assert!(w.touchdown().is_none());
}

#[test]
fn motor_step_response_has_the_published_time_constants() {
    let p = QuadrotorParams::default();
    let (lo, hi) = (300.0, 800.0);
    let mut m = Motors::new(&p, lo);
    for _ in 0..25 {
        m.step([hi; 4], 0.0005); // 12.5 ms
    }
    let up = (m.speeds()[0] - lo) / (hi - lo);
    assert!((up - (1.0 - (-1f64).exp())).abs() < 1e-3, "up {up}");
    let mut m = Motors::new(&p, hi);
    for _ in 0..25 {
        m.step([lo; 4], 0.001); // 25 ms
    }
    let down = (hi - m.speeds()[0]) / (hi - lo);
    assert!((down - (1.0 - (-1f64).exp())).abs() < 1e-3, "down {down}");
    // Commands beyond the limits saturate.
    let mut m = Motors::new(&p, 0.0);
    for _ in 0..1000 {
        m.step([5e3, -1.0, f64::NAN, f64::INFINITY], 0.001);
    }
    let s = m.speeds();
    assert!(
        (s[0] - 1000.0).abs() < 1e-6 && s[1] == 0.0 && s[2] == 0.0 && (s[3] - 1000.0).abs() < 1e-6
    );
}

#[test]
fn ten_degree_roll_step_settles_fast_without_big_overshoot() {
    let mut c = vehicle_sim::WorldConfig::default();
    c.initial.camera_in_target_m.z = 5.0;
    let mut w = World::new(c).unwrap();
    let step = 10f64.to_radians();
    let target = AttitudeTarget {
        attitude: UnitQuaternion::from_euler_angles(step, 0.0, 0.0),
        thrust_n: 2.0 * GRAVITY,
    };
    let mut peak: f64 = 0.0;
    let mut last_outside = 0.0;
    for _ in 0..1500 {
        let t = w.time_s();
        w.set_target(target, t);
        w.step(0.001);
        let roll = roll_of(&w.vehicle_in_world().rotation);
        peak = peak.max(roll);
        if (roll - step).abs() > 0.05 * step {
            last_outside = w.time_s();
        }
    }
    assert!(last_outside < 0.5, "settles (5 % band) at {last_outside} s");
    assert!(peak < 1.2 * step, "overshoot {}", peak / step - 1.0);
}

#[test]
fn tilted_constant_thrust_accelerates_at_g_tan_tilt() {
    let mut w = World::new({
        let mut c = ideal_config();
        c.initial.camera_in_target_m.z = 5.0;
        c
    })
    .unwrap();
    let tilt = 10f64.to_radians();
    let thrust = 2.0 * GRAVITY / tilt.cos();
    let target = AttitudeTarget {
        attitude: UnitQuaternion::from_euler_angles(tilt, 0.0, 0.0),
        thrust_n: thrust,
    };
    fly(&mut w, 1.0, 0.001, |_| target);
    let v0 = w.vehicle_velocity_world();
    let roll0 = w.vehicle_in_world().rotation.euler_angles().0;
    fly(&mut w, 0.1, 0.001, |_| target);
    let a = (w.vehicle_velocity_world() - v0) / 0.1;
    let roll = 0.5 * (roll0 + w.vehicle_in_world().rotation.euler_angles().0);
    // Positive roll tilts the thrust towards -y: a_y = -T sin(roll)/m, a_z = T cos(roll)/m - g.
    assert!((a.y + thrust * roll.sin() / 2.0).abs() < 0.01, "a {a:?}");
    assert!(
        (a.z - (thrust * roll.cos() / 2.0 - GRAVITY)).abs() < 0.01,
        "a {a:?}"
    );
    assert!(
        (a.y + GRAVITY * tilt.tan()).abs() < 0.02 * GRAVITY * tilt.tan(),
        "a_y {} vs g tan",
        a.y
    );

    // With drag the acceleration falls as the speed builds.
    let mut c = vehicle_sim::WorldConfig::default();
    c.initial.camera_in_target_m.z = 5.0;
    let mut w = World::new(c).unwrap();
    let accel_at = |w: &mut World| {
        let v0 = w.vehicle_velocity_world().y;
        fly(w, 0.1, 0.001, |_| target);
        (w.vehicle_velocity_world().y - v0) / 0.1
    };
    fly(&mut w, 0.9, 0.001, |_| target);
    let early = accel_at(&mut w);
    fly(&mut w, 2.0, 0.001, |_| target);
    let late = accel_at(&mut w);
    assert!(
        early < 0.0 && late < 0.0 && late.abs() < early.abs(),
        "early {early}, late {late}"
    );
    assert!(early.abs() < GRAVITY * tilt.tan());
}

#[test]
fn ground_effect_adds_the_cheeseman_bennett_thrust() {
    // Hubs 0.25 m above the 0.60 m surface: camera 0.74 m above the target.
    let make = |x: f64| {
        let mut c = ideal_config();
        c.vehicle.ground_effect = true;
        c.initial.camera_in_target_m = Vector3::new(x, 0.1397, 0.74);
        World::new(c).unwrap()
    };
    let r: f64 = QuadrotorParams::default().rotor_radius_m;
    let gain = 1.0 / (1.0 - (r / (4.0 * 0.25)).powi(2));
    let mut over = make(0.1075);
    fly(&mut over, 0.02, 0.001, hover(2.0 * GRAVITY));
    let a = over.vehicle_velocity_world().z / 0.02;
    assert!(
        (a - GRAVITY * (gain - 1.0)).abs() < 0.02 * GRAVITY * (gain - 1.0),
        "a {a}"
    );
    // Off the surface the floor is 1.85 m below the hubs: gain 1.0006.
    let mut off = make(2.0);
    fly(&mut off, 0.02, 0.001, hover(2.0 * GRAVITY));
    let a_off = off.vehicle_velocity_world().z / 0.02;
    let gain_off = 1.0 / (1.0 - (r / (4.0 * 1.85)).powi(2));
    assert!(
        (a_off - GRAVITY * (gain_off - 1.0)).abs() < 1e-3,
        "a_off {a_off}"
    );
}

#[test]
fn torque_free_body_keeps_angular_momentum_and_energy() {
    let j = Vector3::new(0.02, 0.03, 0.04);
    let mut s = BodyState {
        position: Vector3::zeros(),
        velocity: Vector3::new(1.0, 0.0, 0.0),
        attitude: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        rates: Vector3::new(1.0, 0.5, 2.0),
    };
    let momentum = |s: &BodyState| s.attitude * j.component_mul(&s.rates);
    let energy = |s: &BodyState| 0.5 * s.rates.dot(&j.component_mul(&s.rates));
    let (l0, e0) = (momentum(&s), energy(&s));
    let zero = |_: &BodyState| Wrench {
        force_world: Vector3::zeros(),
        torque_body: Vector3::zeros(),
    };
    for _ in 0..10_000 {
        s = rk4_step(&s, 2.0, &j, 0.001, zero);
    }
    assert!((momentum(&s) - l0).norm() < 1e-6 * l0.norm());
    assert!((energy(&s) - e0).abs() < 1e-6 * e0);
    assert!((s.position - Vector3::new(10.0, 0.0, 0.0)).norm() < 1e-9);
    // The intermediate axis is unstable: the spin really did wander (the test can fail).
    assert!((s.rates - Vector3::new(1.0, 0.5, 2.0)).norm() > 0.1);
}
