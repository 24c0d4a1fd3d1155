//! The carrier: what moves the target. T stays level (Z_T = z_W) at a fixed heading and
//! slides back and forth along its own Y axis, reversing at the ends of its travel, as
//! the thesis's test platform did. On top sits the landing surface, a horizontal
//! rectangle above the target plane; elsewhere under the vehicle is the floor.
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Carrier configuration. Default: the static platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CarrierConfig {
    /// T's origin in W at the middle of the travel, m.
    pub origin_world_m: Vector3<f64>,
    /// Heading of T in W (rotation about z_W), rad. 0: T axes = W axes.
    pub heading_rad: f64,
    /// Cruise speed along Y_T, m/s; 0 is a static platform.
    pub speed_mps: f64,
    /// Length of the travel, m, centred on `origin_world_m`.
    pub travel_m: f64,
    /// Acceleration at the reversals, m/s^2; `None`: instant reversal.
    pub accel_mps2: Option<f64>,
    /// Height of the landing surface above the target plane, m.
    pub surface_height_m: f64,
    /// Centre of the landing surface in T (x, y), m.
    pub surface_centre_m: Vector2<f64>,
    /// Size of the landing surface along X_T and Y_T, m.
    pub surface_size_m: Vector2<f64>,
    /// Level of the floor in T (z), m; the floor does not move with the carrier.
    pub floor_z_m: f64,
}

impl Default for CarrierConfig {
    fn default() -> Self {
        Self::static_platform(0.60)
    }
}

impl CarrierConfig {
    /// A platform that does not move, its surface `surface_height_m` above the target.
    pub fn static_platform(surface_height_m: f64) -> Self {
        Self {
            origin_world_m: Vector3::zeros(),
            heading_rad: 0.0,
            speed_mps: 0.0,
            travel_m: 1.5,
            accel_mps2: None,
            surface_height_m,
            // The target's centre (half of B-E by half of B-C).
            surface_centre_m: Vector2::new(0.1075, 0.1397),
            surface_size_m: Vector2::new(0.8, 0.8),
            floor_z_m: -1.0,
        }
    }
    /// The thesis's moving platform: `speed_mps` along Y_T over 1.5 m, instant reversals.
    pub fn moving(surface_height_m: f64, speed_mps: f64) -> Self {
        Self {
            speed_mps,
            ..Self::static_platform(surface_height_m)
        }
    }
    /// The harder scenario: 0.6 m/s with 2 m/s^2 ramps at the reversals.
    pub fn fast(surface_height_m: f64) -> Self {
        Self {
            speed_mps: 0.6,
            accel_mps2: Some(2.0),
            ..Self::static_platform(surface_height_m)
        }
    }

    /// Whether the point (x, y) in T lies over the landing surface (edges included).
    pub fn over_surface(&self, x: f64, y: f64) -> bool {
        let h = self.surface_size_m / 2.0;
        (x - self.surface_centre_m.x).abs() <= h.x && (y - self.surface_centre_m.y).abs() <= h.y
    }

    /// The level (z in T) under the point (x, y) of T: the surface or the floor.
    pub fn ground_level(&self, x: f64, y: f64) -> f64 {
        if self.over_surface(x, y) {
            self.surface_height_m
        } else {
            self.floor_z_m
        }
    }
}

/// The carrier's state along its travel.
#[derive(Debug, Clone)]
pub struct Carrier {
    config: CarrierConfig,
    rotation: UnitQuaternion<f64>,
    /// Position along Y_T from the middle of the travel, m.
    s: f64,
    /// Velocity along Y_T, m/s.
    v: f64,
    /// +1 heading to +Y_T, -1 to -Y_T.
    dir: f64,
}

impl Carrier {
    /// The carrier at the middle of its travel, starting towards +Y_T at cruise speed.
    pub fn new(config: CarrierConfig) -> Self {
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), config.heading_rad);
        let v = config.speed_mps;
        Self {
            config,
            rotation,
            s: 0.0,
            v,
            dir: 1.0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &CarrierConfig {
        &self.config
    }

    /// Position along the travel (Y_T, from its middle), m.
    pub fn travel_position(&self) -> f64 {
        self.s
    }

    /// T in W.
    pub fn pose_world(&self) -> Isometry3<f64> {
        let p = self.config.origin_world_m + self.rotation * Vector3::new(0.0, self.s, 0.0);
        Isometry3::from_parts(Translation3::from(p), self.rotation)
    }

    /// Velocity of T in W, m/s.
    pub fn velocity_world(&self) -> Vector3<f64> {
        self.rotation * Vector3::new(0.0, self.v, 0.0)
    }

    /// T's rotation in W, R_WT.
    pub fn rotation_world(&self) -> UnitQuaternion<f64> {
        self.rotation
    }

    /// Advance by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        let vmax = self.config.speed_mps;
        if !(dt_s.is_finite() && dt_s > 0.0) || vmax == 0.0 {
            return;
        }
        let half = self.config.travel_m / 2.0;
        match self.config.accel_mps2 {
            None => {
                // Instant reversal: reflect at the ends (exact for any step).
                let mut s = self.s + self.dir * vmax * dt_s;
                for _ in 0..64 {
                    if s > half {
                        s = 2.0 * half - s;
                        self.dir = -1.0;
                    } else if s < -half {
                        s = -2.0 * half - s;
                        self.dir = 1.0;
                    } else {
                        break;
                    }
                }
                self.s = s.clamp(-half, half);
                self.v = self.dir * vmax;
            }
            Some(a) => {
                // Trapezoidal profile: brake when the stopping distance reaches the end.
                let to_end = half - self.dir * self.s;
                let speed_along = self.dir * self.v;
                let acc = if speed_along > 0.0 && speed_along * speed_along / (2.0 * a) >= to_end {
                    -a
                } else if speed_along < vmax {
                    a
                } else {
                    0.0
                };
                let mut v_new = speed_along + acc * dt_s;
                if acc > 0.0 {
                    v_new = v_new.min(vmax);
                }
                let ds = 0.5 * (speed_along + v_new.max(0.0)) * dt_s;
                self.s = (self.s + self.dir * ds).clamp(-half, half);
                if v_new <= 0.0 {
                    // Stopped at the end: turn round.
                    self.dir = -self.dir;
                    self.v = 0.0;
                } else {
                    self.v = self.dir * v_new;
                }
            }
        }
    }
}
