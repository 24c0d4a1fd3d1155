//! Which frames carry which fault: per-kind rates plus blackouts (runs of black
//! frames, as when the wireless link drops for a moment). Deterministic for a seed.

use crate::render::FrameKind;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;

/// The `[faults]` table of a scenario. Rates are per-frame probabilities.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultRates {
    #[serde(default)]
    pub snow: f64,
    #[serde(default)]
    pub tint: f64,
    #[serde(default)]
    pub redblob: f64,
    /// Single black frames.
    #[serde(default)]
    pub black: f64,
    /// Per-frame chance that a blackout starts.
    #[serde(default)]
    pub blackout_rate: f64,
    /// Blackout length, frames, [min, max] inclusive.
    #[serde(default = "default_blackout_frames")]
    pub blackout_frames: [u32; 2],
}

fn default_blackout_frames() -> [u32; 2] {
    [3, 10]
}

impl Default for FaultRates {
    fn default() -> Self {
        FaultRates {
            snow: 0.0,
            tint: 0.0,
            redblob: 0.0,
            black: 0.0,
            blackout_rate: 0.0,
            blackout_frames: default_blackout_frames(),
        }
    }
}

impl FaultRates {
    /// Checks the rates; the error names the key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let rates = [
            ("faults.snow", self.snow),
            ("faults.tint", self.tint),
            ("faults.redblob", self.redblob),
            ("faults.black", self.black),
            ("faults.blackout_rate", self.blackout_rate),
        ];
        for (key, r) in rates {
            if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
                return Err((
                    key.into(),
                    format!("must be a probability in [0, 1], got {r}"),
                ));
            }
        }
        let sum: f64 = rates.iter().map(|(_, r)| r).sum();
        if sum > 1.0 + 1e-9 {
            return Err((
                "faults".into(),
                format!("rates add up to {sum:.3}, more than 1"),
            ));
        }
        let [lo, hi] = self.blackout_frames;
        if lo == 0 || hi < lo || hi > 100_000 {
            return Err((
                "faults.blackout_frames".into(),
                format!("must be [min, max] with 1 <= min <= max <= 100000, got [{lo}, {hi}]"),
            ));
        }
        Ok(())
    }
}

/// Draws frame kinds in order.
#[derive(Debug, Clone)]
pub struct FaultSchedule {
    rates: FaultRates,
    rng: StdRng,
    seed: u64,
    blackout_left: u32,
}

impl FaultSchedule {
    pub fn new(rates: FaultRates, seed: u64) -> FaultSchedule {
        FaultSchedule {
            rates,
            rng: StdRng::seed_from_u64(seed ^ 0xfa01_75c4_ed01_e000),
            seed,
            blackout_left: 0,
        }
    }

    /// The kind of the next frame.
    pub fn next_kind(&mut self) -> FrameKind {
        if self.blackout_left > 0 {
            self.blackout_left -= 1;
            return FrameKind::Black;
        }
        let r = &self.rates;
        let u: f64 = self.rng.random();
        if u < r.blackout_rate {
            let [lo, hi] = r.blackout_frames;
            self.blackout_left = self.rng.random_range(lo..=hi) - 1;
            return FrameKind::Black;
        }
        let mut edge = r.blackout_rate;
        for (rate, kind) in [
            (r.snow, FrameKind::Snow),
            (r.tint, FrameKind::Tint),
            (r.redblob, FrameKind::RedBlob),
            (r.black, FrameKind::Black),
        ] {
            edge += rate;
            if u < edge {
                return kind;
            }
        }
        FrameKind::Good
    }

    /// A generator for the parameters of this frame's fault (kept apart from the
    /// kind draws so that changing one rate does not reshuffle every later frame).
    pub fn parameter_rng(&self, frame: u64) -> StdRng {
        StdRng::seed_from_u64(self.seed ^ frame.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0x0bad_5eed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_and_blackouts_come_out_as_asked() {
        let rates = FaultRates {
            snow: 0.1,
            tint: 0.05,
            redblob: 0.05,
            black: 0.0,
            blackout_rate: 0.01,
            blackout_frames: [5, 5],
        };
        let mut s = FaultSchedule::new(rates, 9);
        let kinds: Vec<FrameKind> = (0..20000).map(|_| s.next_kind()).collect();
        let frac = |k| kinds.iter().filter(|&&x| x == k).count() as f64 / kinds.len() as f64;
        assert!((frac(FrameKind::Snow) - 0.1 * 0.95).abs() < 0.015);
        assert!((frac(FrameKind::Tint) - 0.05 * 0.95).abs() < 0.01);
        // Every black run is exactly 5 long (runs may merge only by chance: allow multiples).
        let mut run = 0;
        for k in kinds.iter().chain(std::iter::once(&FrameKind::Good)) {
            if *k == FrameKind::Black {
                run += 1;
            } else if run > 0 {
                assert_eq!(run % 5, 0, "run of {run}");
                run = 0;
            }
        }
        // Same seed, same schedule.
        let mut again = FaultSchedule::new(s.rates.clone(), 9);
        assert!(kinds.iter().take(500).all(|k| *k == again.next_kind()));
    }

    #[test]
    fn bad_rates_name_the_key() {
        let r = FaultRates {
            tint: 1.5,
            ..FaultRates::default()
        };
        assert_eq!(r.validate().unwrap_err().0, "faults.tint");
        let r = FaultRates {
            blackout_frames: [4, 2],
            ..FaultRates::default()
        };
        assert_eq!(r.validate().unwrap_err().0, "faults.blackout_frames");
    }
}
