//! `FlightConfig`: what one simulated flight is (scenario, seed, faults, latency, wind,
//! rates, limits) and how it resolves into the controller's and the world's own
//! configurations. The scenarios carry the thesis's chapter 5 values so that a run is
//! named, not hand-assembled; anything else is an override on top, checked by the
//! same validation the controller and the simulator apply to themselves.

use controller::{ControllerConfig, PlanKind};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use vehicle_sim::{SimError, WorldConfig};

/// The target centre in T (half of B-E by half of B-C), metres.
pub const TARGET_CENTRE: Vector2<f64> = Vector2::new(0.1075, 0.1397);
/// The thesis's commanded point: the target centre offset by (+0.05, -0.08) m, so the
/// lights and strips stay in view at touchdown height with the camera off-centre.
pub const COMMANDED_XY: Vector2<f64> = Vector2::new(0.1575, 0.0597);
/// Hover height of the camera above the target, metres (thesis: 0.90 m).
pub const HOVER_HEIGHT: f64 = 0.90;

/// Why a flight configuration was refused.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("flight config: {0}")]
    Parse(String),
    #[error("flight config: `{field}` {reason}")]
    Invalid { field: &'static str, reason: String },
    #[error("flight config, controller: {0}")]
    Controller(#[from] controller::ConfigError),
    #[error("flight config, world: {0}")]
    World(#[from] SimError),
}

/// Which of the thesis's chapter 5 experiments to fly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// Hover at 0.90 m over the commanded point, yaw 0, 60 s (figure 5-3).
    Hover,
    /// Land on a static surface 0.60 m above the target (figure 5-5).
    Static,
    /// Land on the carrier, surface 0.45 m above the target, 0.3 m/s along Y,
    /// reversing at the ends of 1.5 m of travel (figure 5-9).
    Moving,
    /// The harder moving variant: 0.6 m/s with 2 m/s^2 ramps at the reversals.
    MovingFast,
}

impl ScenarioKind {
    pub const ALL: [ScenarioKind; 4] = [Self::Hover, Self::Static, Self::Moving, Self::MovingFast];

    pub fn name(self) -> &'static str {
        match self {
            Self::Hover => "hover",
            Self::Static => "static",
            Self::Moving => "moving",
            Self::MovingFast => "moving-fast",
        }
    }

    pub fn lands(self) -> bool {
        self != Self::Hover
    }

    /// Height of the landing surface above the target plane, metres.
    pub fn surface_height(self) -> f64 {
        match self {
            Self::Hover | Self::Static => 0.60,
            Self::Moving | Self::MovingFast => 0.45,
        }
    }

    /// Carrier cruise speed, m/s, and its reversal acceleration (None: instant).
    pub fn carrier_motion(self) -> (f64, Option<f64>) {
        match self {
            Self::Hover | Self::Static => (0.0, None),
            Self::Moving => (0.3, None),
            Self::MovingFast => (0.6, Some(2.0)),
        }
    }

    /// The touchdown bar of the issue: horizontal error of the camera at touchdown to
    /// the commanded point, metres (None for the hover).
    pub fn touchdown_bar(self) -> Option<f64> {
        match self {
            Self::Hover => None,
            Self::Static => Some(0.01),
            Self::Moving | Self::MovingFast => Some(0.02),
        }
    }

    /// Default length limit of the flight, s.
    pub fn default_duration_s(self) -> f64 {
        if self.lands() {
            40.0
        } else {
            60.0
        }
    }
}

impl std::str::FromStr for ScenarioKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown scenario `{s}` (hover, static, moving or moving-fast)"))
    }
}

/// How long a pose takes from capture to the controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum EstimateDelay {
    /// The estimator's own wall-clock time on this frame, as a real pipeline has it
    /// (makes runs differ by fractions of a millisecond between machines).
    Measured,
    /// A fixed time, ms: reproducible to the bit.
    Fixed { ms: f64 },
}

/// When the Vicon-like reference of the camera in T is given to the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferencePolicy {
    /// Never: vision alone, from the first frame.
    Never,
    /// What the thesis took from Vicon: while searching or acquiring, when the
    /// target is lost (hold, climb) and between vision poses that stopped coming
    /// (`Controller::takes_reference`). The controller ignores the others anyway;
    /// withholding them keeps the log honest about what steered.
    SearchAndLost,
    /// At every reference tick.
    Always,
}

/// See the module documentation. Every field has a default; TOML keys are the field
/// names, unknown keys are refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlightConfig {
    pub scenario: ScenarioKind,
    /// Seeds the wind, the fault schedule, the sensor noise and the reference noise.
    pub seed: u64,
    /// About 8 % faulted frames with blackouts, as capture/scenarios/faults8.toml.
    pub faults: bool,
    /// Windows [from, to) of simulated time, s, in which every frame is black (a link
    /// outage injected on purpose, independent of the seed).
    pub blackouts_s: Vec<[f64; 2]>,
    /// Capture-to-estimate time.
    pub estimate_delay: EstimateDelay,
    /// Latency added on top, ms (the thesis's link had 50-100 ms).
    pub added_latency_ms: f64,
    /// Light gusty air (0.5 m/s horizontal, 0.2 m/s vertical gusts) instead of calm.
    pub wind: bool,
    pub frame_rate_hz: f64,
    pub controller_rate_hz: f64,
    pub reference: ReferencePolicy,
    pub reference_rate_hz: f64,
    /// One-sigma noise of the reference position, metres.
    pub reference_noise_m: f64,
    /// Hand the truth pose to the estimator as its seeding reference (the thesis's
    /// Vicon seeding of the fringe integers); off: the moire method seeds itself.
    pub estimator_reference: bool,
    /// Route the carrier velocity through the Vicon wire format (encode, decode,
    /// frames) as the real bridge does, instead of handing it over directly.
    pub carrier_via_vicon: bool,
    /// Report ground contact to the controller (the autopilot's land detector).
    pub contact_report: bool,
    /// Start of the camera relative to the commanded point at hover height, metres:
    /// every flight searches, acquires and converges before its plan proceeds.
    pub start_offset_m: [f64; 3],
    /// Limit of simulated time, s (default: 40 s landing, 60 s hover).
    pub duration_s: Option<f64>,
    /// Simulated time kept after touchdown, s (the spool-down and resting on the surface).
    pub after_touchdown_s: f64,
    /// Overrides of the controller's configuration (keys of `ControllerConfig`).
    pub controller: toml::Table,
    /// Overrides of the world's configuration (keys of `vehicle_sim::WorldConfig`).
    pub world: toml::Table,
}

impl Default for FlightConfig {
    fn default() -> Self {
        Self::new(ScenarioKind::Static)
    }
}

/// The configurations a flight resolves into, validated.
#[derive(Debug, Clone)]
pub struct Resolved {
    pub controller: ControllerConfig,
    pub world: WorldConfig,
    pub duration_s: f64,
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        reason: reason.into(),
    }
}

fn within(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(invalid(field, format!("must lie in [{lo}, {hi}], got {v}")))
    }
}

/// Merges `over` into `base`, tables recursively, other values replaced.
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

fn vec3(v: Vector3<f64>) -> toml::Value {
    toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect())
}

impl FlightConfig {
    /// A scenario with its thesis values and the default options.
    pub fn new(scenario: ScenarioKind) -> Self {
        Self {
            scenario,
            seed: 1,
            faults: false,
            blackouts_s: Vec::new(),
            estimate_delay: EstimateDelay::Measured,
            added_latency_ms: 0.0,
            wind: true,
            frame_rate_hz: 20.0,
            controller_rate_hz: 50.0,
            reference: ReferencePolicy::SearchAndLost,
            reference_rate_hz: 100.0,
            reference_noise_m: 0.0005,
            estimator_reference: false,
            carrier_via_vicon: true,
            contact_report: true,
            start_offset_m: [0.01, -0.01, 0.02],
            duration_s: None,
            after_touchdown_s: 0.5,
            controller: toml::Table::new(),
            world: toml::Table::new(),
        }
    }

    /// Parses a TOML flight file.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        cfg.resolve()?;
        Ok(cfg)
    }

    /// The same flight with another seed.
    pub fn with_seed(&self, seed: u64) -> Self {
        Self {
            seed,
            ..self.clone()
        }
    }

    /// Where the camera starts, in T: the commanded point at hover height, offset.
    pub fn start_position(&self) -> Vector3<f64> {
        Vector3::new(COMMANDED_XY.x, COMMANDED_XY.y, HOVER_HEIGHT)
            + Vector3::from(self.start_offset_m)
    }

    /// The controller configuration of the scenario, before overrides.
    fn scenario_controller(&self) -> ControllerConfig {
        let mut c = ControllerConfig::default();
        c.plan.setpoint = Vector3::new(COMMANDED_XY.x, COMMANDED_XY.y, HOVER_HEIGHT);
        c.plan.yaw = 0.0;
        c.plan.surface_height = self.scenario.surface_height();
        c.plan.kind = if self.scenario.lands() {
            PlanKind::Land
        } else {
            PlanKind::Hover
        };
        c.estimator.pose_rate_hz = self.frame_rate_hz;
        // The moire estimate gives out above ~1.1 m in flight (weak fringes at 1.2 m, too few
        // lights): a lost-target climb higher than that can never re-acquire.
        c.modes.climb_ceiling = 1.0;
        c
    }

    /// The world of the scenario as a TOML table (the world's config only
    /// deserialises, so overrides are merged at the table level).
    fn scenario_world(&self) -> toml::Table {
        let (speed, accel) = self.scenario.carrier_motion();
        let mut carrier = toml::Table::new();
        carrier.insert(
            "surface_height_m".into(),
            self.scenario.surface_height().into(),
        );
        carrier.insert("speed_mps".into(), speed.into());
        carrier.insert("travel_m".into(), 1.5.into());
        if let Some(a) = accel {
            carrier.insert("accel_mps2".into(), a.into());
        }
        let mut initial = toml::Table::new();
        initial.insert("camera_in_target_m".into(), vec3(self.start_position()));
        initial.insert("heading_rad".into(), 0.0.into());
        // Riding along with the carrier: no lurch at t = 0.
        initial.insert(
            "velocity_world_mps".into(),
            vec3(Vector3::new(0.0, speed, 0.0)),
        );
        let mut world = toml::Table::new();
        world.insert("carrier".into(), carrier.into());
        world.insert("initial".into(), initial.into());
        if self.wind {
            let mut wind = toml::Table::new();
            wind.insert("gust_sigma_mps".into(), 0.5.into());
            wind.insert("vertical_gust_sigma_mps".into(), 0.2.into());
            wind.insert("gust_time_constant_s".into(), 2.0.into());
            world.insert("wind".into(), wind.into());
        }
        world.insert(
            "seed".into(),
            toml::Value::Integer((self.seed & 0x7fff_ffff_ffff_ffff) as i64),
        );
        world
    }

    /// Checks every option and resolves the controller's and the world's configs.
    pub fn resolve(&self) -> Result<Resolved, ConfigError> {
        within("frame_rate_hz", self.frame_rate_hz, 1.0, 200.0)?;
        within("controller_rate_hz", self.controller_rate_hz, 1.0, 1000.0)?;
        within("reference_rate_hz", self.reference_rate_hz, 1.0, 1000.0)?;
        within("reference_noise_m", self.reference_noise_m, 0.0, 0.1)?;
        within("added_latency_ms", self.added_latency_ms, 0.0, 1000.0)?;
        if let EstimateDelay::Fixed { ms } = self.estimate_delay {
            within("estimate_delay.ms", ms, 0.0, 1000.0)?;
        }
        within("after_touchdown_s", self.after_touchdown_s, 0.0, 60.0)?;
        for v in self.start_offset_m {
            within("start_offset_m", v, -0.5, 0.5)?;
        }
        let duration_s = self
            .duration_s
            .unwrap_or(self.scenario.default_duration_s());
        within("duration_s", duration_s, 0.01, 3600.0)?;
        for w in &self.blackouts_s {
            if !(w[0].is_finite() && w[1].is_finite() && w[0] >= 0.0 && w[1] >= w[0]) {
                return Err(invalid(
                    "blackouts_s",
                    "each window must be [from, to] with 0 <= from <= to",
                ));
            }
        }
        let mut ctl = toml::Value::try_from(self.scenario_controller())
            .map_err(|e| ConfigError::Parse(e.to_string()))?;
        if let toml::Value::Table(t) = &mut ctl {
            merge(t, &self.controller);
        }
        let controller: ControllerConfig = ctl
            .try_into()
            .map_err(|e| ConfigError::Parse(format!("controller: {e}")))?;
        controller.validate()?;
        let mut world = self.scenario_world();
        merge(&mut world, &self.world);
        let world: WorldConfig = toml::Value::Table(world)
            .try_into()
            .map_err(|e| ConfigError::Parse(format!("world: {e}")))?;
        world.validate()?;
        let surface = world.carrier.surface_height_m;
        if (surface - controller.plan.surface_height).abs() > 1e-9 {
            return Err(invalid(
                "controller.plan.surface_height",
                format!(
                    "{} differs from the world's surface height {surface}",
                    controller.plan.surface_height
                ),
            ));
        }
        Ok(Resolved {
            controller,
            world,
            duration_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_values_reach_both_configs() {
        let r = FlightConfig::new(ScenarioKind::Moving).resolve().unwrap();
        assert_eq!(
            r.controller.plan.setpoint,
            Vector3::new(0.1575, 0.0597, 0.9)
        );
        // The commanded point is the target centre offset by (+0.05, -0.08).
        assert!((COMMANDED_XY - TARGET_CENTRE - Vector2::new(0.05, -0.08)).norm() < 1e-12);
        assert_eq!(r.world.carrier.surface_height_m, 0.45);
        assert_eq!(r.world.carrier.speed_mps, 0.3);
        assert_eq!(r.controller.plan.kind, PlanKind::Land);
        let h = FlightConfig::new(ScenarioKind::Hover).resolve().unwrap();
        assert_eq!(h.controller.plan.kind, PlanKind::Hover);
        assert_eq!(h.duration_s, 60.0);
    }

    #[test]
    fn overrides_merge_and_unknown_keys_are_refused() {
        let c = FlightConfig::from_toml_str(
            "scenario = \"static\"\n[controller.plan]\nhover_s = 1.5\n[world.wind]\ngust_sigma_mps = 0.9\n",
        )
        .unwrap();
        let r = c.resolve().unwrap();
        assert_eq!(r.controller.plan.hover_s, 1.5);
        assert_eq!(
            r.controller.plan.descent_rate,
            ControllerConfig::default().plan.descent_rate
        );
        assert_eq!(r.world.wind.gust_sigma_mps, 0.9);
        assert!(FlightConfig::from_toml_str("scenari = \"static\"").is_err());
        assert!(FlightConfig::from_toml_str("[controller.plan]\nhovr_s = 1.0").is_err());
        assert!(FlightConfig::from_toml_str("[world]\nsed = 1").is_err());
    }

    #[test]
    fn bad_values_name_their_field() {
        let mut c = FlightConfig::new(ScenarioKind::Static);
        c.frame_rate_hz = f64::NAN;
        assert!(matches!(
            c.resolve(),
            Err(ConfigError::Invalid {
                field: "frame_rate_hz",
                ..
            })
        ));
        let mut c = FlightConfig::new(ScenarioKind::Static);
        c.blackouts_s = vec![[2.0, 1.0]];
        assert!(matches!(
            c.resolve(),
            Err(ConfigError::Invalid {
                field: "blackouts_s",
                ..
            })
        ));
        let c = FlightConfig::from_toml_str("[world.carrier]\nsurface_height_m = 0.5");
        assert!(matches!(
            c,
            Err(ConfigError::Invalid {
                field: "controller.plan.surface_height",
                ..
            })
        ));
    }
}
