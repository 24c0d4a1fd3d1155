//! The synthetic camera's own latency, split where it arises.
//!
//! A frame's `capture_ns` is its exposure: for a camera following a vehicle, the time
//! the vehicle's pose held (the pose it renders), so exposure -> frame sent is the
//! camera's latency, a property of the camera like a real one's readout and transfer.
//! It has two parts with different causes, measured apart so a tail can be told:
//! - pose age: exposure -> the camera sampled the pose (how stale the vehicle's newest
//!   pose was: its publish period, its scheduling, or a vehicle that stopped);
//! - render: sampled -> frame sent (the render pool's CPU time and the CPU it gets).
//!
//! A pose that is older than [`MAX_POSE_AGE_PERIODS`] frame periods, unstamped, or
//! stamped in the future (another clock) is refused ([`check_pose_age`]): its frame
//! would claim an exposure that did not happen then. Kept free of the transport so
//! it is tested with plain numbers.

use hdrhistogram::Histogram;

/// A vehicle publishes many poses a frame (200 Hz against 20 frames/s); a newest
/// pose older than this many frame periods means it stopped (ended, crashed or
/// stalled), not that it is slow.
pub const MAX_POSE_AGE_PERIODS: u64 = 1;

/// Why a vehicle pose cannot be a frame's exposure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseRefused {
    /// `t_ns` is 0: the pose has no time.
    Unstamped,
    /// Older than the limit, ns.
    Stale { age_ns: u64 },
    /// Stamped after the camera sampled it, ns ahead: not the camera's clock.
    Future { ahead_ns: u64 },
}

impl std::fmt::Display for PoseRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unstamped => write!(f, "the vehicle's pose has no time stamp"),
            Self::Stale { age_ns } => write!(
                f,
                "the vehicle's newest pose is {:.1} ms old (the vehicle stopped publishing?)",
                *age_ns as f64 * 1e-6
            ),
            Self::Future { ahead_ns } => write!(
                f,
                "the vehicle's pose is stamped {:.1} ms in the future (not CLOCK_MONOTONIC?)",
                *ahead_ns as f64 * 1e-6
            ),
        }
    }
}

/// The age of a pose held at `t_ns` when sampled at `sampled_ns`, if it may be a
/// frame's exposure (at most `max_age_ns` old, stamped, not in the future).
pub fn check_pose_age(t_ns: u64, sampled_ns: u64, max_age_ns: u64) -> Result<u64, PoseRefused> {
    if t_ns == 0 {
        return Err(PoseRefused::Unstamped);
    }
    if t_ns > sampled_ns {
        return Err(PoseRefused::Future {
            ahead_ns: t_ns - sampled_ns,
        });
    }
    let age_ns = sampled_ns - t_ns;
    if age_ns > max_age_ns {
        return Err(PoseRefused::Stale { age_ns });
    }
    Ok(age_ns)
}

/// p50, p99 and max of one part, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Spread {
    pub count: u64,
    pub p50: u64,
    pub p99: u64,
    pub max: u64,
}

impl std::fmt::Display for Spread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ms = |ns: u64| ns as f64 * 1e-6;
        write!(
            f,
            "p50 {:.2} p99 {:.2} max {:.2} ms",
            ms(self.p50),
            ms(self.p99),
            ms(self.max)
        )
    }
}

/// The parts of the camera's latency over a run (microsecond histograms: bounded
/// memory however long the camera runs).
#[derive(Debug, Clone)]
pub struct CameraTiming {
    pose_age: Histogram<u64>,
    render: Histogram<u64>,
    exposure_to_sent: Histogram<u64>,
}

impl Default for CameraTiming {
    fn default() -> Self {
        Self::new()
    }
}

fn micros() -> Histogram<u64> {
    // 1 us .. 1 h, 3 significant digits; the bounds are constants, so this holds.
    Histogram::new_with_bounds(1, 3_600_000_000, 3).unwrap_or_else(|_| Histogram::new(3).unwrap())
}

fn spread(h: &Histogram<u64>) -> Option<Spread> {
    (!h.is_empty()).then(|| Spread {
        count: h.len(),
        p50: h.value_at_quantile(0.5) * 1_000,
        p99: h.value_at_quantile(0.99) * 1_000,
        max: h.max() * 1_000,
    })
}

impl CameraTiming {
    pub fn new() -> Self {
        Self {
            pose_age: micros(),
            render: micros(),
            exposure_to_sent: micros(),
        }
    }

    /// One frame sent: exposed at `exposure_ns`, its pose sampled at `sampled_ns`
    /// (equal to the exposure for a camera that exposes when it samples), sent at
    /// `sent_ns`. Stamps out of order are not recorded (and say so).
    pub fn record(&mut self, exposure_ns: u64, sampled_ns: u64, sent_ns: u64) -> bool {
        if exposure_ns == 0 || exposure_ns > sampled_ns || sampled_ns > sent_ns {
            return false;
        }
        let us = |ns: u64| (ns / 1_000).max(1);
        self.pose_age
            .saturating_record(us(sampled_ns - exposure_ns));
        self.render.saturating_record(us(sent_ns - sampled_ns));
        self.exposure_to_sent
            .saturating_record(us(sent_ns - exposure_ns));
        true
    }

    /// Exposure -> the pose was sampled.
    pub fn pose_age(&self) -> Option<Spread> {
        spread(&self.pose_age)
    }

    /// Sampled -> frame sent.
    pub fn render(&self) -> Option<Spread> {
        spread(&self.render)
    }

    /// Exposure -> frame sent: the camera's latency.
    pub fn exposure_to_sent(&self) -> Option<Spread> {
        spread(&self.exposure_to_sent)
    }

    /// The closing-line text: "camera latency ...; pose age ...; render ...".
    pub fn describe(&self) -> String {
        match (self.exposure_to_sent(), self.pose_age(), self.render()) {
            (Some(all), Some(age), Some(render)) => format!(
                "camera latency (exposure -> frame sent) {all} = pose age {age} + render and send {render}"
            ),
            _ => "camera latency: no frame rendered".to_string(),
        }
    }
}

impl PartialEq for CameraTiming {
    fn eq(&self, other: &Self) -> bool {
        self.pose_age == other.pose_age
            && self.render == other.render
            && self.exposure_to_sent == other.exposure_to_sent
    }
}

impl Eq for CameraTiming {}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_pose_is_an_exposure_only_when_fresh_stamped_and_on_our_clock() {
        let now = 1_000 * MS;
        assert_eq!(check_pose_age(now - 3 * MS, now, 50 * MS), Ok(3 * MS));
        assert_eq!(check_pose_age(now, now, 50 * MS), Ok(0));
        assert_eq!(check_pose_age(now - 50 * MS, now, 50 * MS), Ok(50 * MS));
        assert_eq!(
            check_pose_age(now - 400 * MS, now, 50 * MS),
            Err(PoseRefused::Stale { age_ns: 400 * MS })
        );
        assert_eq!(check_pose_age(0, now, 50 * MS), Err(PoseRefused::Unstamped));
        assert_eq!(
            check_pose_age(now + 2 * MS, now, 50 * MS),
            Err(PoseRefused::Future { ahead_ns: 2 * MS })
        );
        assert!(PoseRefused::Stale { age_ns: 400 * MS }
            .to_string()
            .contains("400.0 ms old"));
    }

    #[test]
    fn the_camera_latency_is_pose_age_plus_render() {
        let mut t = CameraTiming::new();
        assert!(t.exposure_to_sent().is_none());
        assert!(t.describe().contains("no frame"));
        // 100 frames: pose 2 ms old, render 20 ms; one frame 5 ms old, 80 ms render.
        for k in 0..99u64 {
            let exposure = 1_000 * MS + k * 50 * MS;
            assert!(t.record(exposure, exposure + 2 * MS, exposure + 22 * MS));
        }
        let e = 10_000 * MS;
        assert!(t.record(e, e + 5 * MS, e + 85 * MS));
        let near = |got: u64, want: u64| got.abs_diff(want) <= want / 500 + 1_000;
        let age = t.pose_age().unwrap();
        assert_eq!(age.count, 100);
        assert!(near(age.p50, 2 * MS) && near(age.max, 5 * MS), "{age:?}");
        let render = t.render().unwrap();
        assert!(near(render.p50, 20 * MS) && near(render.max, 80 * MS));
        let all = t.exposure_to_sent().unwrap();
        assert!(near(all.p50, 22 * MS) && near(all.p99, 22 * MS) && near(all.max, 85 * MS));
        assert!(t.describe().contains("max 85.0"), "{}", t.describe());
        // Stamps out of order are refused, not recorded as huge values.
        assert!(!t.record(e + 10 * MS, e, e + 20 * MS));
        assert!(!t.record(e, e + 10 * MS, e + 5 * MS));
        assert!(!t.record(0, e, e));
        assert_eq!(t.exposure_to_sent().unwrap().count, 100);
    }
}
