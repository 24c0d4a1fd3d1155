//! Wind: a mean vector plus gusts, each axis a first-order Gauss-Markov process (the
//! low-frequency core of the Dryden model, which at hover speeds has no air-speed
//! dependent length scale worth modelling). Discretised exactly, so the gusts have the
//! configured standard deviation and correlation time for any step size. Seeded.
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Wind configuration. Default: still air.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindConfig {
    /// Mean wind in W, m/s.
    pub mean_world_mps: Vector3<f64>,
    /// Gust standard deviation per horizontal axis, m/s.
    pub gust_sigma_mps: f64,
    /// Vertical gust standard deviation, m/s (smaller near the ground).
    pub vertical_gust_sigma_mps: f64,
    /// Gust correlation time, s (Dryden's L/V; ~ 20 m / 10 m/s outdoors).
    pub gust_time_constant_s: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self::calm()
    }
}

impl WindConfig {
    /// No wind at all.
    pub fn calm() -> Self {
        Self {
            mean_world_mps: Vector3::zeros(),
            gust_sigma_mps: 0.0,
            vertical_gust_sigma_mps: 0.0,
            gust_time_constant_s: 2.0,
        }
    }
    /// Light, gusty air: no mean, 0.5 m/s horizontal and 0.2 m/s vertical gusts.
    pub fn light() -> Self {
        Self {
            mean_world_mps: Vector3::zeros(),
            gust_sigma_mps: 0.5,
            vertical_gust_sigma_mps: 0.2,
            gust_time_constant_s: 2.0,
        }
    }
}

/// The wind's state.
#[derive(Debug, Clone)]
pub struct Wind {
    config: WindConfig,
    gust: Vector3<f64>,
    rng: StdRng,
}

impl Wind {
    /// Wind from `config`, gusts drawn from their stationary distribution with `seed`.
    pub fn new(config: WindConfig, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let s = sigmas(&config);
        let gust = Vector3::from_fn(|i, _| s[i] * rng.sample::<f64, _>(StandardNormal));
        Self { config, gust, rng }
    }

    /// Wind velocity in W now, m/s.
    pub fn velocity_world(&self) -> Vector3<f64> {
        self.config.mean_world_mps + self.gust
    }

    /// Advance the gusts by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let a = (-dt_s / self.config.gust_time_constant_s).exp();
        let b = (1.0 - a * a).sqrt();
        let s = sigmas(&self.config);
        for (g, s) in self.gust.iter_mut().zip(s) {
            let n: f64 = self.rng.sample(StandardNormal);
            *g = a * *g + b * s * n;
        }
    }
}

fn sigmas(c: &WindConfig) -> [f64; 3] {
    [
        c.gust_sigma_mps,
        c.gust_sigma_mps,
        c.vertical_gust_sigma_mps,
    ]
}
