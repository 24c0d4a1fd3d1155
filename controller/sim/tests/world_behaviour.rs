//! The world against the problem's geometry and closed forms: frames, the carrier's
//! travel, touchdown on the surface or the floor, resting and lift-off, the failsafe,
//! seeded gusts, the mixer's saturation, the config file.
mod common;
use common::{fly, ideal_config};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use vehicle_sim::mixer::Mixer;
use vehicle_sim::wind::Wind;
use vehicle_sim::{
    AttitudeTarget, CarrierConfig, QuadrotorParams, WindConfig, World, WorldConfig, GRAVITY,
};

fn level(thrust_n: f64) -> impl FnMut(f64) -> AttitudeTarget {
    move |_| AttitudeTarget {
        attitude: UnitQuaternion::identity(),
        thrust_n,
    }
}

#[test]
fn level_vehicle_has_the_conventions_level_camera_and_yaw() {
    let w = World::new(WorldConfig::default()).unwrap();
    let r = w.camera_in_target().rotation.to_rotation_matrix();
    assert!((r.matrix() - Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))).norm() < 1e-12);
    assert!(
        (w.camera_in_target().translation.vector - Vector3::new(0.1075, 0.1397, 1.2)).norm()
            < 1e-12
    );
    // CONVENTIONS' yaw = 0.1 example: q = (0, 0.99875, -0.049979, 0). A body heading psi
    // turns the image the other way: R_TL Rz(yaw) = Rz(-yaw) R_TL.
    let mut c = WorldConfig::default();
    c.initial.heading_rad = -0.1;
    let q = World::new(c).unwrap().camera_in_target().rotation;
    let q = if q.w < 0.0 {
        -q.into_inner()
    } else {
        q.into_inner()
    };
    let want = [0.0, 0.99875, -0.049979, 0.0];
    for (a, b) in [q.w, q.i, q.j, q.k].iter().zip(want) {
        assert!((a - b).abs() < 1e-5, "{q:?}");
    }
}

/// The triangle wave of a platform starting mid-travel towards +Y.
fn triangle(t: f64, v: f64, travel: f64) -> f64 {
    let half = travel / 2.0;
    let period = 2.0 * travel / v;
    let u = ((t * v / travel / 2.0 + 0.25).fract() * period) * v; // distance from -half going up
    if u <= travel {
        -half + u
    } else {
        half - (u - travel)
    }
}

#[test]
fn carrier_reverses_at_the_travel_ends_at_the_configured_speed() {
    let c = WorldConfig {
        carrier: CarrierConfig::moving(0.45, 0.3),
        ..Default::default()
    };
    let mut w = World::new(c).unwrap();
    for _ in 0..1200 {
        fly(&mut w, 0.01, 0.01, level(2.0 * GRAVITY));
        let t = w.time_s();
        let want = triangle(t, 0.3, 1.5);
        assert!((w.carrier_travel_position() - want).abs() < 1e-9, "t {t}");
        assert!((w.carrier_velocity_world().norm() - 0.3).abs() < 1e-12);
        assert!((w.carrier_in_world().translation.y - want).abs() < 1e-9);
    }
    // The harder scenario: 0.6 m/s with ramps, never past the ends, turning round.
    let c = WorldConfig {
        carrier: CarrierConfig::fast(0.45),
        ..Default::default()
    };
    let mut w = World::new(c).unwrap();
    let (mut lo, mut hi, mut vmax, mut turns, mut last_sign) = (0f64, 0f64, 0f64, 0, 1.0);
    for _ in 0..2000 {
        fly(&mut w, 0.01, 0.01, level(2.0 * GRAVITY));
        let (s, v) = (w.carrier_travel_position(), w.carrier_velocity_world().y);
        lo = lo.min(s);
        hi = hi.max(s);
        vmax = vmax.max(v.abs());
        if v != 0.0 && v.signum() != last_sign {
            turns += 1;
            last_sign = v.signum();
        }
    }
    assert!(
        (0.74..=0.75 + 1e-12).contains(&hi) && (-0.75 - 1e-12..=-0.74).contains(&lo),
        "{lo} {hi}"
    );
    assert!((vmax - 0.6).abs() < 1e-9);
    assert!(turns >= 4, "turns {turns}");
}

fn drop_from(camera: Vector3<f64>, carrier: CarrierConfig) -> World {
    let mut c = ideal_config();
    c.carrier = carrier;
    c.initial.motors_spinning = false;
    c.initial.camera_in_target_m = camera;
    let mut w = World::new(c).unwrap();
    fly(&mut w, 1.5, 0.001, level(0.0));
    w
}

#[test]
fn touchdown_on_the_surface_after_a_free_fall() {
    // Gear bottom at 1.2 + 0.05 - 0.15 = 1.10 m, surface at 0.60 m: a 0.5 m drop.
    let w = drop_from(
        Vector3::new(0.1075, 0.1397, 1.2),
        CarrierConfig::static_platform(0.60),
    );
    let td = w.touchdown().expect("touched down");
    let t = (2.0 * 0.5 / GRAVITY).sqrt();
    assert!(td.on_surface);
    assert!((td.t_s - t).abs() <= 0.0011, "t {}", td.t_s);
    assert!(
        (td.vertical_speed - GRAVITY * t).abs() < 0.011,
        "v {}",
        td.vertical_speed
    );
    assert!(td.horizontal_speed_rel_surface < 1e-9);
    assert!(w.landed() && w.landed_on_surface());
    // At rest the camera is 0.10 m above the surface.
    assert!((w.camera_in_target().translation.z - 0.70).abs() < 1e-9);
}

#[test]
fn touchdown_on_the_floor_beside_the_surface() {
    // x = 1.5 m is outside the 0.8 m surface; the floor is at -1.0 m: a 2.1 m drop.
    let w = drop_from(
        Vector3::new(1.5, 0.1397, 1.2),
        CarrierConfig::static_platform(0.60),
    );
    let td = w.touchdown().expect("touched down");
    assert!(!td.on_surface);
    assert!(
        (td.t_s - (2.0 * 2.1 / GRAVITY).sqrt()).abs() <= 0.0011,
        "t {}",
        td.t_s
    );
    assert!(w.landed() && !w.landed_on_surface());
    assert!((w.camera_in_target().translation.z - (-0.90)).abs() < 1e-9);
}

#[test]
fn resting_on_the_moving_carrier_rides_along_until_thrust_lifts_off() {
    let w0 = drop_from(
        Vector3::new(0.1075, 0.1397, 1.2),
        CarrierConfig::moving(0.45, 0.3),
    );
    let td = w0.touchdown().unwrap();
    assert!(td.on_surface);
    // The vehicle fell straight down in W while the surface moved at 0.3 m/s.
    assert!((td.horizontal_speed_rel_surface - 0.3).abs() < 1e-9);
    let mut w = w0.clone();
    let pose = w.camera_in_target();
    fly(&mut w, 2.0, 0.01, level(0.5 * 2.0 * GRAVITY));
    assert!(w.landed());
    assert!((w.camera_in_target().translation.vector - pose.translation.vector).norm() < 1e-9);
    assert!((w.vehicle_velocity_world() - w.carrier_velocity_world()).norm() < 1e-12);
    // Thrust above the weight lifts it off; the first touchdown stays recorded.
    fly(&mut w, 0.5, 0.01, level(1.3 * 2.0 * GRAVITY));
    assert!(!w.landed());
    assert!(w.camera_in_target().translation.z > pose.translation.z + 0.05);
    assert_eq!(w.touchdown(), Some(td));
}

#[test]
fn stale_setpoint_triggers_a_level_slow_descent() {
    let mut w = World::new(WorldConfig::default()).unwrap();
    let tilted = AttitudeTarget {
        attitude: UnitQuaternion::from_euler_angles(0.2, 0.0, 0.0),
        thrust_n: 25.0,
    };
    w.set_target(tilted, 0.0);
    w.step(0.4);
    assert!(!w.failsafe());
    w.step(2.6);
    assert!(w.failsafe());
    let up = w.vehicle_in_world().rotation * Vector3::z();
    assert!(up.z > (1f64.to_radians()).cos(), "level within 1 deg");
    assert!(
        (w.vehicle_velocity_world().z + 0.3).abs() < 0.05,
        "sink {}",
        w.vehicle_velocity_world().z
    );
    // A fresh setpoint ends it.
    let t = w.time_s();
    w.set_target(
        AttitudeTarget {
            attitude: UnitQuaternion::identity(),
            thrust_n: 2.0 * GRAVITY,
        },
        t,
    );
    w.step(0.01);
    assert!(!w.failsafe());
}

fn gusty(seed: u64) -> World {
    let c = WorldConfig {
        wind: WindConfig::light(),
        seed,
        ..Default::default()
    };
    let mut w = World::new(c).unwrap();
    fly(&mut w, 3.0, 0.02, level(2.0 * GRAVITY));
    w
}

#[test]
fn same_seed_same_trajectory_other_seed_other_gusts() {
    let (a, b, c) = (gusty(7), gusty(7), gusty(8));
    assert_eq!(a.camera_in_target(), b.camera_in_target());
    assert_eq!(a.wind_world(), b.wind_world());
    assert!((a.wind_world() - c.wind_world()).norm() > 1e-3);
    assert!(
        (a.camera_in_target().translation.vector - c.camera_in_target().translation.vector).norm()
            > 1e-4
    );
    // The gusts push the vehicle: it is no longer where it started.
    assert!(
        (a.camera_in_target().translation.vector - Vector3::new(0.1075, 0.1397, 1.2)).norm() > 1e-3
    );
}

#[test]
fn gusts_have_the_configured_sigma_and_correlation() {
    let cfg = WindConfig::light();
    let mut wind = Wind::new(cfg.clone(), 3);
    let dt = 0.5;
    let (mut n, mut sum2, mut lag) = (0.0, 0.0, 0.0);
    let mut prev = wind.velocity_world().x;
    for _ in 0..200_000 {
        wind.step(dt);
        let x = wind.velocity_world().x;
        sum2 += x * x;
        lag += x * prev;
        prev = x;
        n += 1.0;
    }
    let sigma = (sum2 / n).sqrt();
    assert!(
        (sigma - cfg.gust_sigma_mps).abs() < 0.02 * cfg.gust_sigma_mps,
        "sigma {sigma}"
    );
    let rho = lag / sum2;
    let want = (-dt / cfg.gust_time_constant_s).exp();
    assert!((rho - want).abs() < 0.02, "rho {rho} vs {want}");
}

#[test]
fn mixer_keeps_roll_and_pitch_and_gives_up_yaw_first() {
    let p = QuadrotorParams::default();
    let mixer = Mixer::new(&p).unwrap();
    let produced = |f: &[f64; 4]| {
        let mut u = [0.0; 4];
        for (i, r) in p.rotors.iter().enumerate() {
            u[0] += f[i];
            u[1] += r.y_m * f[i];
            u[2] -= r.x_m * f[i];
            u[3] += r.spin.yaw_sign() * p.moment_constant * f[i];
        }
        u
    };
    // Unsaturated: exact.
    let f = mixer.thrusts(20.0, &Vector3::new(0.3, -0.2, 0.05));
    let u = produced(&f);
    for (a, b) in u.iter().zip([20.0, 0.3, -0.2, 0.05]) {
        assert!((a - b).abs() < 1e-9, "{u:?}");
    }
    // Roll plus strong yaw near the top: roll is kept, yaw is cut, all within limits.
    let fmax = p.max_rotor_thrust_n();
    let f = mixer.thrusts(30.0, &Vector3::new(1.5, 0.0, 0.5));
    let u = produced(&f);
    assert!(
        f.iter().all(|&x| (0.0..=fmax + 1e-12).contains(&x)),
        "{f:?}"
    );
    assert!((u[1] - 1.5).abs() < 1e-9, "roll kept: {u:?}");
    assert!(u[3] >= 0.0 && u[3] < 0.5, "yaw cut: {u:?}");
    // Zero collective: no thrust is added to make torque.
    let f = mixer.thrusts(0.0, &Vector3::new(1.0, 1.0, 1.0));
    assert!(f.iter().all(|&x| x == 0.0), "{f:?}");
}

#[test]
fn config_file_defaults_missing_keys_and_refuses_unknown_or_unphysical_ones() {
    let c: WorldConfig =
        toml::from_str("seed = 4\n[carrier]\nspeed_mps = 0.3\nsurface_height_m = 0.45\n").unwrap();
    assert_eq!(c.seed, 4);
    assert_eq!(c.vehicle, QuadrotorParams::default());
    assert!(c.validate().is_ok());
    assert!(toml::from_str::<WorldConfig>("[carrier]\nsped_mps = 0.3\n").is_err());
    let mut bad = WorldConfig::default();
    bad.vehicle.mass_kg = -1.0;
    assert!(World::new(bad).is_err());
    let mut bad = WorldConfig::default();
    bad.wind.gust_time_constant_s = f64::NAN;
    assert!(bad.validate().is_err());
    let mut bad = WorldConfig::default();
    for r in bad.vehicle.rotors.iter_mut() {
        r.spin = vehicle_sim::params::Spin::Cw;
    }
    assert!(
        bad.validate().is_err(),
        "all rotors one way: no yaw control"
    );
}

/// A hop: resting on the surface, a short burst of thrust with a tilt lifts the vehicle
/// off, and the tilt starts at once, so one foot moves down from exactly the surface
/// level in its first free substep. The gear must land on the surface again and rest
/// there (never sink through it): every foot stays at or above the surface, and the
/// world reports landed.
#[test]
fn a_hop_with_a_tilt_lands_again_on_the_surface() {
    for (roll, burst_s) in [(-0.2, 0.05), (0.2, 0.05), (-0.1, 0.1), (0.0, 0.08)] {
        let mut w = drop_from(
            Vector3::new(0.1075, 0.1397, 1.2),
            CarrierConfig::static_platform(0.60),
        );
        assert!(w.landed());
        let tilted = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
        let mut lifted = false;
        for _ in 0..(burst_s * 1000.0) as usize {
            fly(&mut w, 0.001, 0.001, move |_| AttitudeTarget {
                attitude: tilted,
                thrust_n: 1.2 * 2.0 * GRAVITY,
            });
            lifted |= !w.landed();
        }
        // The level burst lifts off; a tilted one may put a foot straight back
        // onto the surface, which then holds the vehicle again (no pivoting gear).
        assert!(lifted || roll != 0.0, "the level burst did not lift off");
        let mut lowest = f64::INFINITY;
        for _ in 0..2000 {
            fly(&mut w, 0.001, 0.001, level(0.3 * 2.0 * GRAVITY));
            let body = w.vehicle_in_world();
            for foot in w.config().mount.feet() {
                lowest = lowest.min((body * nalgebra::Point3::from(foot)).z);
            }
        }
        assert!(w.landed_on_surface(), "roll {roll}: not resting");
        assert!(
            lowest >= 0.60 - 1e-6,
            "roll {roll}: a foot sank to {lowest}"
        );
        assert!((w.camera_in_target().translation.z - 0.70).abs() < 0.01);
    }
}
