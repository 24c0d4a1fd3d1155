//! The fast weaving approach of `kind = "approach"` (see [`Approach`]).

use super::motion::{amplitude_ok, angle_ok, check, period_ok, SpecError, CENTRE};
use estimator::Pose;
use nalgebra::Vector3;
use serde::Deserialize;
use std::f64::consts::TAU;

/// A fast approach: from `altitude[0]` down to `altitude[1]` over `duration` s
/// (after `hold` s), weaving over `centre` as a vehicle closing in at speed does
/// while its position loop corrects: a sinusoid per axis of `period` s and seeded
/// phase, its half-range narrowing from `extent` to `extent_end` with the descent.
/// The camera is fixed to the vehicle and leans with it: accelerating by `a`, a
/// multirotor tilts its thrust, and the optical axis, by atan(|a_xy| / (g + a_z)),
/// the camera looking away from where it accelerates to. The heading sways by
/// `yaw_sway` about `yaw` with a peak rate of `yaw_rate` (rad/s).
///
/// The defaults are `scenarios/rolling.toml`'s approach for the eye camera: 0.80 to
/// 0.41 m in 7 s, horizontal speed 0.25 m/s median and 0.38 m/s peak, leaning up to
/// 7.5 degrees, heading rate up to 30 degrees/s, all five lights over 20 px inside
/// the image. The target fills the view's height (0.28 of 0.40 m at 0.41 m), so the
/// weave runs mostly along X, and `centre` is where a level camera sees the target
/// in the middle of the image (the principal point is right of centre).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Approach {
    pub centre: [f64; 2],
    /// Start and end heights, m.
    pub altitude: [f64; 2],
    pub hold: f64,
    pub duration: f64,
    /// Weave half-ranges in X and Y at the start and the end height, m (the view
    /// narrows as the camera descends).
    pub extent: [f64; 2],
    pub extent_end: [f64; 2],
    /// Weave periods in X and Y, s.
    pub period: [f64; 2],
    /// Mean heading, its sway amplitude (rad) and peak rate (rad/s).
    pub yaw: f64,
    pub yaw_sway: f64,
    pub yaw_rate: f64,
}

impl Default for Approach {
    fn default() -> Self {
        Approach {
            centre: [0.135, CENTRE[1]],
            altitude: [0.80, 0.41],
            hold: 0.0,
            duration: 7.0,
            extent: [0.11, 0.025],
            extent_end: [0.09, 0.015],
            period: [1.85, 3.1],
            yaw: 0.0,
            yaw_sway: 0.08,
            yaw_rate: 30f64.to_radians(),
        }
    }
}

impl Approach {
    pub(super) fn validate(&self) -> Result<(), SpecError> {
        let finite = |v: &[f64], max: f64| v.iter().all(|v| v.is_finite() && v.abs() < max);
        let time = |t: f64| t.is_finite() && (0.0..1e5).contains(&t);
        let heights = self.altitude.iter().all(|h| (0.02..50.0).contains(h));
        let periods = self.period.iter().all(|p| period_ok(*p));
        // A sway faster than 20 Hz would alias between frames and sub-exposures.
        let rate = finite(&[self.yaw_rate], 10.0)
            && self.yaw_rate >= 0.0
            && (self.yaw_sway == 0.0 || self.yaw_rate * 0.05 <= TAU * self.yaw_sway);
        let m = "must be 0 to 10 m";
        check(finite(&self.centre, 100.0), "centre", "must be finite")?;
        check(heights, "altitude", "must be [start, end] in 0.02 .. 50 m")?;
        check(time(self.hold), "hold", "must be 0 to 1e5 s")?;
        let duration = time(self.duration) && self.duration > 0.0;
        check(duration, "duration", "must be > 0 s, < 1e5 s")?;
        check(amplitude_ok(&self.extent), "extent", m)?;
        check(amplitude_ok(&self.extent_end), "extent_end", m)?;
        check(periods, "period", "must be 0.05 to 1e5 s")?;
        check(finite(&[self.yaw], 10.0), "yaw", "must be within 10 rad")?;
        check(angle_ok(self.yaw_sway), "yaw_sway", "must be 0 to 1.2 rad")?;
        let most = "must be 0 to 10 rad/s and at most 125 yaw_sway (rad/s)";
        check(rate, "yaw_rate", most)
    }

    /// Position at `t` s; `phase` holds the seeded phases of the X and Y weaves.
    fn position(&self, phase: &[f64; 3], t: f64) -> Vector3<f64> {
        let x = ((t - self.hold) / self.duration).clamp(0.0, 1.0);
        let e = x * x * (3.0 - 2.0 * x);
        let z = self.altitude[0] + (self.altitude[1] - self.altitude[0]) * e;
        let xy = [0, 1].map(|i| {
            let a = self.extent[i] + (self.extent_end[i] - self.extent[i]) * e;
            self.centre[i] + a * (TAU / self.period[i] * t + phase[i]).sin()
        });
        Vector3::new(xy[0], xy[1], z)
    }

    pub(super) fn pose(&self, phase: &[f64; 3], t: f64) -> Pose {
        // The acceleration by central differences (to 1e-5 m/s^2), whatever the path.
        const DT: f64 = 1e-3;
        const G: f64 = 9.81; // m/s^2
        let p = self.position(phase, t);
        let a = (self.position(phase, t + DT) - 2.0 * p + self.position(phase, t - DT)) / (DT * DT);
        let yaw = if self.yaw_sway > 0.0 && self.yaw_rate > 0.0 {
            self.yaw + self.yaw_sway * (self.yaw_rate / self.yaw_sway * t + phase[2]).sin()
        } else {
            self.yaw
        };
        // The optical axis along -(a_x, a_y, g + a_z) = (tx, ty, -1) in T, which in the
        // conventions' angles is L Rz(yaw) (tan roll, -tan pitch / cos roll, 1) up to
        // scale. (The floor of 1 m/s^2 only keeps the lean finite in a free fall.)
        let up = (G + a.z).max(1.0);
        let (tx, ty) = (-a.x / up, -a.y / up);
        let (s, c) = yaw.sin_cos();
        let roll = (c * tx - s * ty).atan();
        let pitch = ((s * tx + c * ty) * roll.cos()).atan();
        Pose::from_rpy(p, roll, pitch, yaw)
    }
}
