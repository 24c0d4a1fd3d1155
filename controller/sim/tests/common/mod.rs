//! Shared set-ups for the behaviour tests.
#![allow(dead_code)]
use nalgebra::UnitQuaternion;
use vehicle_sim::{AttitudeTarget, World, WorldConfig};

/// Default world without drag or ground effect, so closed forms hold exactly.
pub fn ideal_config() -> WorldConfig {
    let mut c = WorldConfig::default();
    c.vehicle.body_drag_area_m2 = 0.0;
    c.vehicle.rotor_drag_coefficient = 0.0;
    c.vehicle.ground_effect = false;
    c
}

/// Step `world` for `seconds` in `dt` steps, sending `target(t)` before each step.
pub fn fly<F: FnMut(f64) -> AttitudeTarget>(
    world: &mut World,
    seconds: f64,
    dt: f64,
    mut target: F,
) {
    let n = (seconds / dt).round() as usize;
    for _ in 0..n {
        let t = world.time_s();
        world.set_target(target(t), t);
        world.step(dt);
    }
}

/// Roll (about body x) of R_TB, rad.
pub fn roll_of(q: &UnitQuaternion<f64>) -> f64 {
    q.euler_angles().0
}
