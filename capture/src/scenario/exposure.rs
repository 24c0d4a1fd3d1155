//! The `[exposure]` table: the camera's exposure on a bad day, as gains per frame
//! and per row ([`ExposureSpec::row_gain`]) that the renderer applies in linear
//! light before blur, gamma and noise ([`crate::render::exposure`]).
//!
//! ```toml
//! [exposure]
//! auto_step = 0.4          # auto-exposure: a step changes the level to a random
//! auto_rate = 0.05         #   1 +- 0.4 of nominal, at 5 % of frames (0 ..= 1)
//! flicker_hz = 100.0       # lights on 50 Hz mains flicker at 100 Hz (0: none)
//! flicker_depth = 0.3      # 1 + depth cos(2 pi f t + phase), 0 ..= 1
//! flicker_phase = 0.0      # rad at t = 0
//! backlight_flicker = false  # the target's DC-powered back light does not flicker
//! dim_per_s = 0.02         # the target's light fades 2 % of its start per second ...
//! dim_floor = 0.3          # ... down to 30 % of it
//! ```
//!
//! Why the pieces are as they are:
//! - An auto-exposure step sets a new level drawn uniformly in `1 +- auto_step` of the
//!   nominal one, rather than multiplying the last (a random walk would drift to
//!   black or white over a long flight; a real loop hunts around its set point). The
//!   level holds until the next step; steps and levels come from a hash of the seed
//!   and the frame, so any frame's level is known without rendering those before.
//!   It is the camera's gain, so it scales all light, ambient and emitted.
//! - Flicker is of the room's light (the floor, enclosure and ink it lights). A row
//!   collects light over its exposure window [t - e/2, t + e/2], so its gain is the
//!   exact mean of the cosine over it: `1 + depth sinc(pi f e) cos(2 pi f t + phase)`;
//!   an exposure of a whole number of flicker periods (10 ms at 100 Hz) removes it.
//!   Row r's t is its own through a rolling shutter (bands `H / (f readout)` rows
//!   apart), the frame's through a global one (the whole frame flickers from frame
//!   to frame, unless the frame rate divides f: at 20 frames/s and 100 Hz every
//!   frame sees the same phase).
//! - The target's back light and red lights are DC-powered LEDs: they do not flicker
//!   unless `backlight_flicker = true`; they dim (a battery sagging, LEDs warming)
//!   linearly from t = 0 by `dim_per_s` of their start per second to `dim_floor`.

use crate::render::exposure::RowGain;
use serde::Deserialize;

/// The `[exposure]` table of a scenario; every key optional, the defaults change
/// nothing.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureSpec {
    /// Half-range of the auto-exposure level around nominal (0 ..= 0.9).
    #[serde(default)]
    pub auto_step: f64,
    /// Per-frame probability of an auto-exposure step (0, or 1e-4 ..= 1).
    #[serde(default)]
    pub auto_rate: f64,
    /// Flicker frequency of the room's lights, Hz: twice the mains' (0: none).
    #[serde(default)]
    pub flicker_hz: f64,
    /// Flicker depth (0 ..= 1): the light is 1 + depth cos(...).
    #[serde(default)]
    pub flicker_depth: f64,
    /// Flicker phase at t = 0, rad.
    #[serde(default)]
    pub flicker_phase: f64,
    /// The target's own light flickers too (an AC-powered back light).
    #[serde(default)]
    pub backlight_flicker: bool,
    /// Fade of the target's light, fraction of its start per second (0 ..= 10).
    #[serde(default)]
    pub dim_per_s: f64,
    /// Floor of the fade, fraction of the start (0 ..= 1).
    #[serde(default)]
    pub dim_floor: f64,
}

/// Smallest non-zero step rate: finding a frame's level searches back to the last
/// step, which this keeps to about 1e4 frames.
pub const MIN_AUTO_RATE: f64 = 1e-4;

/// Most frames searched back for the last auto-exposure step (at the smallest rate
/// one is missed beyond it with probability e^-100).
const MAX_LOOKBACK: u64 = 1_000_000;

impl ExposureSpec {
    /// Checks every key; the error names it (`exposure.KEY`).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let ranges = [
            ("auto_step", self.auto_step, 0.0, 0.9),
            ("auto_rate", self.auto_rate, 0.0, 1.0),
            ("flicker_hz", self.flicker_hz, 0.0, 10_000.0),
            ("flicker_depth", self.flicker_depth, 0.0, 1.0),
            ("flicker_phase", self.flicker_phase, -1e3, 1e3),
            ("dim_per_s", self.dim_per_s, 0.0, 10.0),
            ("dim_floor", self.dim_floor, 0.0, 1.0),
        ];
        for (key, v, lo, hi) in ranges {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err((
                    format!("exposure.{key}"),
                    format!("must be {lo} to {hi}, got {v}"),
                ));
            }
        }
        if self.auto_rate > 0.0 && self.auto_rate < MIN_AUTO_RATE {
            return Err((
                "exposure.auto_rate".into(),
                format!(
                    "must be 0 or at least {MIN_AUTO_RATE} a frame, got {}",
                    self.auto_rate
                ),
            ));
        }
        Ok(())
    }

    /// True when no key changes anything: the frames are rendered without gains.
    pub fn is_identity(&self) -> bool {
        let auto = self.auto_step == 0.0 || self.auto_rate == 0.0;
        let flicker = self.flicker_hz == 0.0 || self.flicker_depth == 0.0;
        auto && flicker && self.dim_per_s == 0.0
    }

    /// Frame `frame`'s auto-exposure step, if it has one: the new level.
    fn step_at(&self, seed: u64, frame: u64) -> Option<f64> {
        if frame == 0 {
            return None;
        }
        let h = splitmix(seed ^ 0x0a07_0e59_05e5 ^ splitmix(frame));
        if unit(h) >= self.auto_rate {
            return None;
        }
        Some(1.0 + self.auto_step * (2.0 * unit(splitmix(h)) - 1.0))
    }

    /// The auto-exposure level of frame `frame` (1 until the first step), for the
    /// scenario's `seed`.
    pub fn auto_level(&self, seed: u64, frame: u64) -> f64 {
        if self.auto_step == 0.0 || self.auto_rate == 0.0 {
            return 1.0;
        }
        let oldest = frame.saturating_sub(MAX_LOOKBACK);
        (oldest..=frame)
            .rev()
            .find_map(|f| self.step_at(seed, f))
            .unwrap_or(1.0)
    }

    /// The frames (of the first `frames`) where the level steps, with the new level.
    pub fn steps(&self, seed: u64, frames: u64) -> Vec<(u64, f64)> {
        if self.auto_step == 0.0 || self.auto_rate == 0.0 {
            return Vec::new();
        }
        (0..frames)
            .filter_map(|f| self.step_at(seed, f).map(|l| (f, l)))
            .collect()
    }

    /// The room light's mean over the window `exposure_s` long centred on `t_s`
    /// (s from the scenario's start), 1 without flicker.
    pub fn flicker(&self, t_s: f64, exposure_s: f64) -> f64 {
        if self.flicker_hz == 0.0 || self.flicker_depth == 0.0 {
            return 1.0;
        }
        let x = std::f64::consts::PI * self.flicker_hz * exposure_s.max(0.0);
        let sinc = if x.abs() < 1e-9 { 1.0 } else { x.sin() / x };
        let phase = std::f64::consts::TAU * self.flicker_hz * t_s + self.flicker_phase;
        1.0 + self.flicker_depth * sinc * phase.cos()
    }

    /// The target's own light at `t_s` (s from the start), 1 at the start.
    pub fn dimming(&self, t_s: f64) -> f64 {
        if self.dim_per_s == 0.0 {
            return 1.0;
        }
        (1.0 - self.dim_per_s * t_s.max(0.0)).max(self.dim_floor)
    }

    /// The gains of a row whose exposure is centred `t_s` s from the start and lasts
    /// `exposure_s`, in a frame of auto-exposure level `level` ([`Self::auto_level`],
    /// once a frame: it searches back to the last step).
    pub fn row_gain(&self, level: f64, t_s: f64, exposure_s: f64) -> RowGain {
        let flicker = self.flicker(t_s, exposure_s);
        let own = if self.backlight_flicker { flicker } else { 1.0 };
        RowGain {
            ambient: (level * flicker) as f32,
            emitted: (level * own * self.dimming(t_s)) as f32,
        }
        .sanitised()
    }
}

/// SplitMix64's finaliser: a well-mixed hash of one word.
fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A hash as a uniform value in [0, 1).
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ExposureSpec {
        ExposureSpec {
            auto_step: 0.4,
            auto_rate: 0.05,
            flicker_hz: 100.0,
            flicker_depth: 0.3,
            dim_per_s: 0.02,
            dim_floor: 0.4,
            ..ExposureSpec::default()
        }
    }

    #[test]
    fn levels_hold_between_steps_and_stay_in_range() {
        let s = spec();
        let steps = s.steps(1, 2000);
        // About 5 % of frames, each level within +-40 %.
        assert!((60..=140).contains(&steps.len()), "{}", steps.len());
        assert!(steps.iter().all(|(_, l)| (0.6..=1.4).contains(l)));
        let mut level = 1.0;
        let mut next = steps.iter().peekable();
        for f in 0..2000 {
            if let Some((_, l)) = next.next_if(|(at, _)| *at == f) {
                level = *l;
            }
            assert_eq!(s.auto_level(1, f), level, "frame {f}");
        }
        assert_ne!(s.steps(2, 2000), steps, "the seed picks the steps");
    }

    #[test]
    fn flicker_averages_over_the_exposure() {
        let s = spec();
        assert!((s.flicker(0.0, 0.0) - 1.3).abs() < 1e-12);
        assert!((s.flicker(0.005, 0.0) - 0.7).abs() < 1e-12);
        // A whole period of exposure: no flicker left.
        assert!((s.flicker(0.0013, 0.01) - 1.0).abs() < 1e-12);
        // Numerical mean over a 4 ms window against the closed form.
        let (t, e) = (0.0037, 0.004);
        let n = 10_000;
        let mean: f64 = (0..n)
            .map(|i| s.flicker(t - e / 2.0 + (i as f64 + 0.5) / n as f64 * e, 0.0))
            .sum::<f64>()
            / n as f64;
        assert!((s.flicker(t, e) - mean).abs() < 1e-6);
    }

    #[test]
    fn dimming_fades_to_its_floor_and_spares_nothing_else() {
        let s = spec();
        assert_eq!(s.dimming(0.0), 1.0);
        assert!((s.dimming(10.0) - 0.8).abs() < 1e-12);
        assert_eq!(s.dimming(100.0), 0.4);
        let g = ExposureSpec {
            dim_per_s: 0.02,
            ..ExposureSpec::default()
        }
        .row_gain(1.0, 10.0, 0.004);
        assert_eq!(g.ambient, 1.0);
        assert!((g.emitted - 0.8).abs() < 1e-6);
        assert!(ExposureSpec::default().is_identity());
    }

    #[test]
    fn bad_values_name_their_key() {
        let cases = [
            (
                "auto_step",
                ExposureSpec {
                    auto_step: 1.5,
                    ..spec()
                },
            ),
            (
                "auto_rate",
                ExposureSpec {
                    auto_rate: 1e-9,
                    ..spec()
                },
            ),
            (
                "flicker_hz",
                ExposureSpec {
                    flicker_hz: f64::NAN,
                    ..spec()
                },
            ),
            (
                "flicker_depth",
                ExposureSpec {
                    flicker_depth: -0.1,
                    ..spec()
                },
            ),
            (
                "dim_floor",
                ExposureSpec {
                    dim_floor: 2.0,
                    ..spec()
                },
            ),
        ];
        for (key, s) in cases {
            let (k, _) = s.validate().unwrap_err();
            assert_eq!(k, format!("exposure.{key}"));
        }
        assert!(spec().validate().is_ok());
    }
}
