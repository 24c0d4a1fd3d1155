//! The simulated clock's schedules: periodic events (frames, references, controller
//! steps) at exact multiples of their period, in integer nanoseconds, so rates that do
//! not divide a second (30 Hz) never drift and one run is bit-for-bit reproducible.

/// Ticks at `round(k * 1e9 / rate)` ns, k = 0, 1, 2, ...
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Periodic {
    rate_hz: f64,
    k: u64,
}

impl Periodic {
    /// `rate_hz` must be finite and positive (the flight config checks it).
    pub fn new(rate_hz: f64) -> Self {
        Self { rate_hz, k: 0 }
    }

    /// Time of the next tick, ns.
    pub fn next_ns(&self) -> u64 {
        let t = (self.k as f64 * 1e9 / self.rate_hz).round();
        if t.is_finite() && t >= 0.0 && t < u64::MAX as f64 {
            t as u64
        } else {
            u64::MAX
        }
    }

    /// True, and moves on, when the next tick is at or before `now_ns`.
    pub fn due(&mut self, now_ns: u64) -> bool {
        if self.next_ns() <= now_ns {
            self.k += 1;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_hertz_lands_on_whole_seconds() {
        let mut p = Periodic::new(30.0);
        let mut ticks = Vec::new();
        for t in (0..=2_000_000_000u64).step_by(1_000_000) {
            while p.due(t) {
                ticks.push(t);
            }
        }
        // 0 .. 2 s inclusive: 61 ticks, one exactly at each whole second.
        assert_eq!(ticks.len(), 61);
        assert!(ticks.contains(&1_000_000_000) && ticks.contains(&2_000_000_000));
        assert_eq!(Periodic::new(20.0).next_ns(), 0);
    }
}
