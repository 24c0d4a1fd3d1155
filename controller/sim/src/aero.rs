//! Aerodynamic forces other than thrust: ground effect on the thrust, rotor drag and
//! body drag, all on the velocity relative to the air (so wind enters here only).
use nalgebra::Vector3;

/// Cheeseman-Bennett ground effect: thrust in ground effect over thrust out of it,
/// 1 / (1 - (R / 4z)^2), for a rotor of radius `radius_m` at `height_m` above the surface
/// under it, clamped to [1, `max_gain`] (the formula diverges at z = R/4 and is not
/// fitted below z ~ R/2). Non-finite or non-positive heights give `max_gain`.
pub fn ground_effect_gain(radius_m: f64, height_m: f64, max_gain: f64) -> f64 {
    let max_gain = if max_gain.is_finite() {
        max_gain.max(1.0)
    } else {
        1.0
    };
    if height_m.is_nan() || height_m <= 0.0 {
        return max_gain;
    }
    let r = radius_m / (4.0 * height_m);
    let d = 1.0 - r * r;
    if d <= 0.0 {
        return max_gain;
    }
    (1.0 / d).clamp(1.0, max_gain)
}

/// Rotor drag on one rotor (body frame): opposite the air-relative hub velocity in the
/// rotor disc plane, proportional to rotor speed (the Gazebo motor model's form).
pub fn rotor_drag(
    coefficient: f64,
    rotor_speed: f64,
    hub_air_velocity_b: &Vector3<f64>,
) -> Vector3<f64> {
    let mut v = *hub_air_velocity_b;
    v.z = 0.0;
    -coefficient * rotor_speed.abs() * v
}

/// Quadratic body drag, -1/2 rho CdA |v| v, on the air-relative velocity (any frame).
pub fn body_drag(air_density: f64, drag_area_m2: f64, air_velocity: &Vector3<f64>) -> Vector3<f64> {
    -0.5 * air_density * drag_area_m2 * air_velocity.norm() * air_velocity
}
