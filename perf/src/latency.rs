//! Per-stage latency histograms (HdrHistogram) and their percentile summaries.
//!
//! HdrHistogram keeps every recorded value to 3 significant digits over 1 ns .. 60 s in
//! fixed memory, so tails (p99, max) are exact enough to judge a real-time pipeline,
//! unlike a running mean or a sampled reservoir. Values beyond the range are clamped
//! to it (counted, never lost) rather than rejected.

use crate::stage::Stage;
use hdrhistogram::Histogram;

/// Largest latency tracked, ns (anything slower is clamped: it is already a failure).
pub const MAX_TRACKABLE_NS: u64 = 60_000_000_000;

/// Significant decimal digits kept by every histogram.
pub const SIGNIFICANT_DIGITS: u8 = 3;

/// An empty latency histogram in ns with the crate's range and precision.
pub fn new_histogram() -> Histogram<u64> {
    // Constant bounds inside HdrHistogram's valid range (low >= 1, high >= 2 * low,
    // sigfig <= 5): creation cannot fail for any input.
    Histogram::new_with_bounds(1, MAX_TRACKABLE_NS, SIGNIFICANT_DIGITS)
        .expect("constant histogram bounds are valid")
}

/// Percentile summary of one histogram, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Summary {
    pub count: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub max: u64,
}

impl Summary {
    /// Summary of `h` (all zeros when it is empty).
    pub fn of(h: &Histogram<u64>) -> Summary {
        if h.is_empty() {
            return Summary::default();
        }
        Summary {
            count: h.len(),
            p50: h.value_at_quantile(0.50),
            p90: h.value_at_quantile(0.90),
            p99: h.value_at_quantile(0.99),
            max: h.max(),
        }
    }
}

/// Records `value_ns` into `h`, clamped to the trackable range.
pub fn record(h: &mut Histogram<u64>, value_ns: u64) {
    h.saturating_record(value_ns.clamp(1, MAX_TRACKABLE_NS));
}

/// One histogram per [`Stage`].
#[derive(Debug, Clone)]
pub struct StageHistograms {
    hists: Vec<Histogram<u64>>,
}

impl Default for StageHistograms {
    fn default() -> Self {
        Self::new()
    }
}

impl StageHistograms {
    pub fn new() -> Self {
        Self {
            hists: Stage::ALL.iter().map(|_| new_histogram()).collect(),
        }
    }

    /// Records one latency of `stage`.
    pub fn record(&mut self, stage: Stage, value_ns: u64) {
        record(&mut self.hists[stage.index()], value_ns);
    }

    /// Records every span that is known (`None` spans are skipped).
    pub fn record_spans(&mut self, spans: &[(Stage, Option<u64>)]) {
        for (stage, v) in spans {
            if let Some(v) = v {
                self.record(*stage, *v);
            }
        }
    }

    pub fn get(&self, stage: Stage) -> &Histogram<u64> {
        &self.hists[stage.index()]
    }

    pub fn summary(&self, stage: Stage) -> Summary {
        Summary::of(self.get(stage))
    }

    /// Adds every histogram of `other` (an interval into the run's total).
    pub fn add(&mut self, other: &StageHistograms) {
        for (a, b) in self.hists.iter_mut().zip(&other.hists) {
            // Same bounds on both sides: `add` only fails when `b` holds values `a`
            // cannot, which `record` never lets happen.
            let _ = a.add(b);
        }
    }

    /// Empties every histogram (start of a new interval).
    pub fn reset(&mut self) {
        for h in &mut self.hists {
            h.reset();
        }
    }

    /// True when nothing was recorded in any stage.
    pub fn is_empty(&self) -> bool {
        self.hists.iter().all(|h| h.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        // 1..=1000 us: p50 = 500 us, p90 = 900 us, p99 = 990 us, max = 1000 us, to the
        // histogram's 3 significant digits.
        let mut s = StageHistograms::new();
        for us in 1..=1000u64 {
            s.record(Stage::Estimation, us * 1_000);
        }
        let m = s.summary(Stage::Estimation);
        assert_eq!(m.count, 1000);
        let close = |a: u64, b: u64| (a as f64 - b as f64).abs() <= b as f64 * 1e-3;
        assert!(close(m.p50, 500_000), "{m:?}");
        assert!(close(m.p90, 900_000), "{m:?}");
        assert!(close(m.p99, 990_000), "{m:?}");
        assert!(close(m.max, 1_000_000), "{m:?}");
        assert_eq!(s.summary(Stage::PoseHop), Summary::default());
    }

    #[test]
    fn out_of_range_values_are_clamped_not_lost_and_intervals_add_up() {
        let mut a = StageHistograms::new();
        a.record(Stage::PoseHop, 0);
        a.record(Stage::PoseHop, u64::MAX);
        let m = a.summary(Stage::PoseHop);
        assert_eq!(m.count, 2);
        assert!(m.max >= MAX_TRACKABLE_NS && m.max <= MAX_TRACKABLE_NS + MAX_TRACKABLE_NS / 500);

        let mut total = StageHistograms::new();
        total.add(&a);
        total.add(&a);
        assert_eq!(total.summary(Stage::PoseHop).count, 4);
        a.reset();
        assert!(a.is_empty());
        assert!(!total.is_empty());
    }
}
