//! Random and mutated inputs never panic: configuration text, carrier poses, clock
//! rates, logs full of non-finite numbers, and short flights with random options.

use flight::carrier_link::CarrierLink;
use flight::clock::Periodic;
use flight::{fly, EstimateDelay, FlightConfig, ScenarioKind, Summary, SummaryOptions};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

const VALID: &str = "scenario = \"moving\"\nseed = 4\nfaults = true\nadded_latency_ms = 50.0\n\
frame_rate_hz = 20.0\nblackouts_s = [[1.0, 2.0]]\n[controller.plan]\nhover_s = 1.0\n\
[world.wind]\ngust_sigma_mps = 0.3\n";

fn num() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:?}")),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("\"x\"".to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_text_is_refused_or_accepted_never_a_panic(text in "\\PC{0,300}") {
        let _ = FlightConfig::from_toml_str(&text);
    }

    #[test]
    fn mutated_numbers_never_panic(n in 0usize..9, v in num()) {
        // Replace the n-th number of a valid file by something arbitrary.
        let mut count = 0;
        let mut out = String::new();
        let mut in_num = false;
        for c in VALID.chars() {
            let digit = c.is_ascii_digit() || (in_num && c == '.');
            if digit && !in_num {
                if count == n { out.push_str(&v); }
                count += 1;
            }
            if !(digit && count == n + 1) { out.push(c); }
            in_num = digit;
        }
        if let Ok(cfg) = FlightConfig::from_toml_str(&out) {
            prop_assert!(cfg.resolve().is_ok());
        }
    }

    #[test]
    fn carrier_link_takes_any_pose(ps in prop::collection::vec((any::<f64>(), any::<f64>(), any::<f64>()), 1..20)) {
        let mut link = CarrierLink::new(true);
        for (k, (x, y, z)) in ps.into_iter().enumerate() {
            let pose = Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity());
            if let Some(v) = link.report(k as u64 * 10_000_000, &pose, Vector3::new(x, y, z)) {
                prop_assert!(v.iter().all(|c| !c.is_nan()) || !(x.is_finite() && y.is_finite() && z.is_finite()));
            }
        }
    }

    #[test]
    fn clock_takes_any_rate(rate in any::<f64>(), now in any::<u64>()) {
        let mut p = Periodic::new(rate);
        let _ = p.next_ns();
        let _ = p.due(now);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4))]

    /// Short flights with random options: a log or an error, never a panic; the
    /// summary of whatever came out, too.
    #[test]
    fn short_random_flights_never_panic(
        kind in 0usize..4,
        seed in any::<u64>(),
        latency in 0.0f64..150.0,
        rate in 5.0f64..40.0,
        faults in any::<bool>(),
        offset in prop::array::uniform3(-0.3f64..0.3),
    ) {
        let cfg = FlightConfig {
            seed,
            faults,
            added_latency_ms: latency,
            frame_rate_hz: rate,
            estimate_delay: EstimateDelay::Fixed { ms: 2.0 },
            start_offset_m: offset,
            duration_s: Some(0.4),
            ..FlightConfig::new(ScenarioKind::ALL[kind])
        };
        if let Ok(log) = fly(&cfg, |_| {}) {
            let s = Summary::from_log(&log, SummaryOptions::for_scenario(cfg.scenario));
            prop_assert!(s.valid_fraction >= 0.0 && s.valid_fraction <= 1.0);
            let _ = s.to_string();
        }
    }
}
