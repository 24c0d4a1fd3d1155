//! Camera trajectories: hover, wander, descent, a fast weaving approach, and static
//! grids like the thesis's accuracy tests (altitude bands x attitude bands, the
//! target fully in view).
//!
//! Continuous motions are sums of a few sinusoids with seeded frequencies and
//! phases: smooth (a vehicle cannot jump), bounded, and the pose at time t is a pure
//! function of (spec, seed, t), so a scenario replays identically, at any t: a
//! rolling-shutter or blurred frame is rendered from the poses within its exposure.

use estimator::{Camera, Pose, Target};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::de::IgnoredAny;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::f64::consts::TAU;

pub use super::approach::Approach;

/// The `[motion]` table: `kind` picks the trajectory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum MotionSpec {
    Hover(Hover),
    Wander(Wander),
    Descent(Descent),
    Approach(Approach),
    Grid(Grid),
}

pub(super) const CENTRE: [f64; 3] = [0.1075, 0.1397, 0.6];

/// The sway a hover and a descent carry on top of their path: position, tilt and yaw
/// wiggles. One set of keys for both, flattened into their tables.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Sway {
    /// Amplitude per axis, m (the `sway` key).
    #[serde(rename = "sway", default = "sway")]
    pub amplitude: [f64; 3],
    /// Roll and pitch amplitude, rad.
    #[serde(default = "tilt")]
    pub tilt: f64,
    /// Mean yaw and its sway, rad.
    #[serde(default)]
    pub yaw: f64,
    #[serde(default = "yaw_sway")]
    pub yaw_sway: f64,
    /// Typical sway period, s.
    #[serde(default = "period")]
    pub period: f64,
    /// Keys of the table that no field took: serde cannot deny unknown fields through
    /// `flatten`, so [`Sway::validate`] refuses them by name.
    #[serde(flatten)]
    unknown: BTreeMap<String, IgnoredAny>,
}

/// Hold a point with a little sway in position and attitude.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Hover {
    #[serde(default = "centre")]
    pub centre: [f64; 3],
    #[serde(flatten)]
    pub sway: Sway,
}

/// Roam over the target within bounds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wander {
    #[serde(default = "centre2")]
    pub centre: [f64; 2],
    /// Half-range in X and Y, m.
    #[serde(default = "extent")]
    pub extent: [f64; 2],
    /// Height band [low, high], m.
    #[serde(default = "altitude")]
    pub altitude: [f64; 2],
    /// Roll and pitch amplitude, rad.
    #[serde(default = "wander_tilt")]
    pub tilt: f64,
    /// Yaw band [low, high], rad.
    #[serde(default = "yaw_band")]
    pub yaw: [f64; 2],
    #[serde(default = "wander_period")]
    pub period: f64,
}

/// Hover at `start` for `hold` s, descend to `end` over `duration` s, hover there.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Descent {
    #[serde(default = "descent_start")]
    pub start: [f64; 3],
    #[serde(default = "descent_end")]
    pub end: [f64; 3],
    #[serde(default = "hold")]
    pub hold: f64,
    #[serde(default = "duration")]
    pub duration: f64,
    #[serde(flatten)]
    pub sway: Sway,
}

/// Static poses: `per_cell` random poses in each (altitude band x tilt band) cell.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Height bands [low, high], m.
    pub altitudes: Vec<[f64; 2]>,
    /// Tilt bands [low, high] (angle of the optical axis from the vertical), rad.
    pub tilts: Vec<[f64; 2]>,
    #[serde(default = "per_cell")]
    pub per_cell: u32,
    /// Yaw band, rad.
    #[serde(default = "grid_yaw")]
    pub yaw: [f64; 2],
    /// Every light centre at least this far inside the image, px.
    #[serde(default = "margin")]
    pub margin: f64,
}

fn centre() -> [f64; 3] {
    CENTRE
}
fn centre2() -> [f64; 2] {
    [CENTRE[0], CENTRE[1]]
}
fn sway() -> [f64; 3] {
    [0.01, 0.01, 0.005]
}
fn tilt() -> f64 {
    0.03
}
fn yaw_sway() -> f64 {
    0.05
}
fn period() -> f64 {
    5.0
}
fn extent() -> [f64; 2] {
    [0.06, 0.08]
}
fn altitude() -> [f64; 2] {
    [0.45, 0.9]
}
fn wander_tilt() -> f64 {
    0.12
}
fn yaw_band() -> [f64; 2] {
    [-0.4, 0.4]
}
fn wander_period() -> f64 {
    9.0
}
fn descent_start() -> [f64; 3] {
    [CENTRE[0], CENTRE[1], 0.9]
}
fn descent_end() -> [f64; 3] {
    [CENTRE[0], CENTRE[1], 0.32]
}
fn hold() -> f64 {
    1.0
}
fn duration() -> f64 {
    6.0
}
fn per_cell() -> u32 {
    10
}
fn grid_yaw() -> [f64; 2] {
    [-0.15, 0.15]
}
fn margin() -> f64 {
    12.0
}

/// A seeded smooth signal in [-1, 1]: two sinusoids, the second faster.
#[derive(Debug, Clone, Copy)]
struct Wiggle {
    w: [f64; 2],
    phase: [f64; 2],
}

impl Wiggle {
    fn new(rng: &mut StdRng, period: f64) -> Wiggle {
        let w1 = TAU / period * rng.random_range(0.7..1.3);
        Wiggle {
            w: [w1, w1 * rng.random_range(1.7..2.9)],
            phase: [rng.random_range(0.0..TAU), rng.random_range(0.0..TAU)],
        }
    }
    fn at(&self, t: f64) -> f64 {
        ((self.w[0] * t + self.phase[0]).sin() + 0.5 * (self.w[1] * t + self.phase[1]).sin()) / 1.5
    }
}

/// A trajectory ready to give poses.
#[derive(Debug, Clone)]
pub struct Motion {
    spec: MotionSpec,
    /// x, y, z, roll, pitch, yaw signals.
    wiggles: [Wiggle; 6],
    /// An approach's X weave, Y weave and heading phases, rad.
    phases: [f64; 3],
    /// The grid's poses, drawn up front.
    grid: Vec<Pose>,
}

/// Why a motion cannot be built: the key and the problem.
pub type SpecError = (String, String);

pub(super) fn check(ok: bool, key: &str, problem: &str) -> Result<(), SpecError> {
    if ok {
        Ok(())
    } else {
        Err((format!("motion.{key}"), problem.to_string()))
    }
}

fn band_ok(b: [f64; 2], lo: f64, hi: f64) -> bool {
    b.iter().all(|v| v.is_finite()) && b[0] <= b[1] && b[0] >= lo && b[1] <= hi
}

pub(super) fn amplitude_ok(a: &[f64]) -> bool {
    a.iter().all(|v| v.is_finite() && *v >= 0.0 && *v < 10.0)
}
pub(super) fn angle_ok(a: f64) -> bool {
    a.is_finite() && (0.0..1.2).contains(&a)
}
pub(super) fn period_ok(p: f64) -> bool {
    p.is_finite() && p > 0.05 && p < 1e5
}

impl Sway {
    fn validate(&self) -> Result<(), SpecError> {
        if let Some(key) = self.unknown.keys().next() {
            return Err((
                format!("motion.{key}"),
                "is not a key of this motion".into(),
            ));
        }
        check(amplitude_ok(&self.amplitude), "sway", "must be 0 to 10 m")?;
        check(angle_ok(self.tilt), "tilt", "must be 0 to 1.2 rad")?;
        check(
            self.yaw.is_finite() && amplitude_ok(&[self.yaw_sway]),
            "yaw_sway",
            "must be finite, >= 0",
        )?;
        check(period_ok(self.period), "period", "must be 0.05 to 1e5 s")
    }

    /// The pose swaying about `centre`, `s(k)` the k-th wiggle (x, y, z, roll, pitch,
    /// yaw) at this instant.
    fn about(&self, centre: [f64; 3], s: impl Fn(usize) -> f64) -> Pose {
        let a = self.amplitude;
        Pose::from_rpy(
            Vector3::new(
                centre[0] + a[0] * s(0),
                centre[1] + a[1] * s(1),
                centre[2] + a[2] * s(2),
            ),
            self.tilt * s(3),
            self.tilt * s(4),
            self.yaw + self.yaw_sway * s(5),
        )
    }
}

impl MotionSpec {
    /// Checks values; the error names the key.
    pub fn validate(&self) -> Result<(), SpecError> {
        let pos = |p: &[f64; 3]| p.iter().all(|v| v.is_finite()) && p[2] > 0.02 && p[2] < 50.0;
        match self {
            MotionSpec::Hover(h) => {
                check(
                    pos(&h.centre),
                    "centre",
                    "must be finite with 0.02 m < z < 50 m",
                )?;
                h.sway.validate()
            }
            MotionSpec::Wander(w) => {
                check(
                    w.centre.iter().all(|v| v.is_finite()),
                    "centre",
                    "must be finite",
                )?;
                check(amplitude_ok(&w.extent), "extent", "must be 0 to 10 m")?;
                check(
                    band_ok(w.altitude, 0.02, 50.0),
                    "altitude",
                    "must be [low, high] in 0.02 .. 50 m",
                )?;
                check(angle_ok(w.tilt), "tilt", "must be 0 to 1.2 rad")?;
                check(
                    band_ok(w.yaw, -10.0, 10.0),
                    "yaw",
                    "must be [low, high] within +-10 rad",
                )?;
                check(period_ok(w.period), "period", "must be 0.05 to 1e5 s")
            }
            MotionSpec::Descent(d) => {
                check(
                    pos(&d.start),
                    "start",
                    "must be finite with 0.02 m < z < 50 m",
                )?;
                check(pos(&d.end), "end", "must be finite with 0.02 m < z < 50 m")?;
                check(
                    d.hold.is_finite() && d.hold >= 0.0,
                    "hold",
                    "must be >= 0 s",
                )?;
                check(
                    d.duration.is_finite() && d.duration > 0.0,
                    "duration",
                    "must be > 0 s",
                )?;
                d.sway.validate()
            }
            MotionSpec::Approach(a) => a.validate(),
            MotionSpec::Grid(g) => {
                check(
                    !g.altitudes.is_empty(),
                    "altitudes",
                    "needs at least one band",
                )?;
                check(!g.tilts.is_empty(), "tilts", "needs at least one band")?;
                for b in &g.altitudes {
                    check(
                        band_ok(*b, 0.05, 50.0),
                        "altitudes",
                        "bands must be [low, high] in 0.05 .. 50 m",
                    )?;
                }
                for b in &g.tilts {
                    check(
                        band_ok(*b, 0.0, 1.2),
                        "tilts",
                        "bands must be [low, high] in 0 .. 1.2 rad",
                    )?;
                }
                check(
                    (1..=100_000).contains(&g.per_cell),
                    "per_cell",
                    "must be 1 to 100000",
                )?;
                check(
                    band_ok(g.yaw, -10.0, 10.0),
                    "yaw",
                    "must be [low, high] within +-10 rad",
                )?;
                check(
                    g.margin.is_finite() && (0.0..200.0).contains(&g.margin),
                    "margin",
                    "must be 0 to 200 px",
                )
            }
        }
    }
}

impl Motion {
    pub fn new(
        spec: MotionSpec,
        seed: u64,
        camera: &Camera,
        target: &Target,
    ) -> Result<Motion, SpecError> {
        spec.validate()?;
        let mut rng = StdRng::seed_from_u64(seed ^ 0x6d07_1011);
        let p = match &spec {
            MotionSpec::Hover(h) => h.sway.period,
            MotionSpec::Wander(w) => w.period,
            MotionSpec::Descent(d) => d.sway.period,
            MotionSpec::Approach(_) | MotionSpec::Grid(_) => 1.0,
        };
        let wiggles = [0; 6].map(|_| Wiggle::new(&mut rng, p));
        // Drawn after the wiggles, for an approach only: other kinds keep their poses.
        let phases = match &spec {
            MotionSpec::Approach(_) => [0; 3].map(|_| rng.random_range(0.0..TAU)),
            _ => [0.0; 3],
        };
        let grid = match &spec {
            MotionSpec::Grid(g) => grid_poses(g, &mut rng, camera, target)?,
            _ => Vec::new(),
        };
        Ok(Motion {
            spec,
            wiggles,
            phases,
            grid,
        })
    }

    /// The specification this motion was built from.
    pub fn spec(&self) -> &MotionSpec {
        &self.spec
    }

    /// The number of frames the motion defines (a grid's poses), if it fixes one.
    pub fn frames(&self) -> Option<u64> {
        match self.spec {
            MotionSpec::Grid(_) => Some(self.grid.len() as u64),
            _ => None,
        }
    }

    /// The camera pose of `frame` at time `t` s. Continuous motions depend on `t`
    /// alone, at any instant (within a frame's exposure too); a grid's poses are
    /// still, one per frame.
    pub fn pose(&self, frame: u64, t: f64) -> Pose {
        let s = |k: usize| self.wiggles[k].at(t);
        match &self.spec {
            MotionSpec::Hover(h) => h.sway.about(h.centre, s),
            MotionSpec::Wander(w) => {
                let z = w.altitude[0] + (w.altitude[1] - w.altitude[0]) * (0.5 + 0.5 * s(2));
                let p = Vector3::new(
                    w.centre[0] + w.extent[0] * s(0),
                    w.centre[1] + w.extent[1] * s(1),
                    z,
                );
                let yaw = 0.5 * (w.yaw[0] + w.yaw[1]) + 0.5 * (w.yaw[1] - w.yaw[0]) * s(5);
                Pose::from_rpy(p, w.tilt * s(3), w.tilt * s(4), yaw)
            }
            MotionSpec::Descent(d) => {
                let x = ((t - d.hold) / d.duration).clamp(0.0, 1.0);
                let e = x * x * (3.0 - 2.0 * x);
                let c = [0, 1, 2].map(|i| d.start[i] + (d.end[i] - d.start[i]) * e);
                d.sway.about(c, s)
            }
            MotionSpec::Approach(a) => a.pose(&self.phases, t),
            MotionSpec::Grid(_) => self.grid[(frame as usize) % self.grid.len()],
        }
    }
}

pub use estimator::score::target_in_view;

fn grid_poses(
    g: &Grid,
    rng: &mut StdRng,
    camera: &Camera,
    target: &Target,
) -> Result<Vec<Pose>, SpecError> {
    let lights = target.light_positions();
    let mid = lights
        .iter()
        .fold(Vector3::zeros(), |a, l| a + Vector3::new(l.x, l.y, 0.0))
        / 5.0;
    let mut poses = Vec::new();
    for alt in &g.altitudes {
        for tilt in &g.tilts {
            for _ in 0..g.per_cell {
                let mut found = None;
                for _ in 0..5000 {
                    let h = rng.random_range(alt[0]..=alt[1]);
                    let tau = rng.random_range(tilt[0]..=tilt[1]);
                    let dir = rng.random_range(0.0..TAU);
                    let yaw = rng.random_range(g.yaw[0]..=g.yaw[1]);
                    let (roll, pitch) = (tau * dir.cos(), tau * dir.sin());
                    // Aim the optical axis near the target's middle, then jitter.
                    let p0 = Vector3::new(mid.x, mid.y, h);
                    let axis =
                        Pose::from_rpy(p0, roll, pitch, yaw).camera_to_target_dir(&Vector3::z());
                    let reach = h / -axis.z.min(-0.1);
                    let j = 0.25 * h;
                    let p = Vector3::new(
                        mid.x - axis.x * reach + rng.random_range(-j..=j),
                        mid.y - axis.y * reach + rng.random_range(-j..=j),
                        h,
                    );
                    let pose = Pose::from_rpy(p, roll, pitch, yaw);
                    if target_in_view(camera, target, &pose, g.margin) {
                        found = Some(pose);
                        break;
                    }
                }
                let pose = found.ok_or_else(|| {
                    (
                        "motion.altitudes".to_string(),
                        format!(
                            "no pose at {:.2} .. {:.2} m with tilt {:.3} .. {:.3} rad keeps the whole target in view",
                            alt[0], alt[1], tilt[0], tilt[1]
                        ),
                    )
                })?;
                poses.push(pose);
            }
        }
    }
    Ok(poses)
}
