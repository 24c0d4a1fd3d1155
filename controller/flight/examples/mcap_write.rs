//! Cost of the flight log as MCAP: flies a 40 s moving flight (seed 1, fixed 2 ms
//! estimate) once, then writes `flight.mcap` and, for comparison, the CSV files N
//! times each; prints the sizes and the median and p99 write times.
//!
//! `cargo run --release -p flight --example mcap_write -- [N] [DIR]` (N = 50, DIR = a
//! temporary directory).

use flight::{fly, write_csv, write_mcap, EstimateDelay, FlightConfig, ScenarioKind};
use std::time::Instant;

fn percentiles(mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(50), |s| s.parse())?.max(1);
    let dir = args.next().map_or_else(
        || std::env::temp_dir().join(format!("mcap-write-{}", std::process::id())),
        Into::into,
    );
    let cfg = FlightConfig {
        estimate_delay: EstimateDelay::Fixed { ms: 2.0 },
        duration_s: Some(40.0),
        after_touchdown_s: 40.0,
        ..FlightConfig::new(ScenarioKind::Moving)
    };
    let log = fly(&cfg, |_| {})?;
    println!(
        "flight: {:.2} s simulated, {} frames, {} steps, touchdown {}",
        log.flown_s,
        log.frames.len(),
        log.steps.len(),
        log.touchdown.is_some()
    );
    let (mut mcap_ms, mut csv_ms) = (Vec::new(), Vec::new());
    let mut mcap_path = dir.clone();
    for _ in 0..n {
        let t = Instant::now();
        mcap_path = write_mcap(&log, &dir)?.0;
        mcap_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        write_csv(&log, &dir)?;
        csv_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let size = |name: &str| std::fs::metadata(dir.join(name)).map_or(0, |m| m.len());
    let csv_bytes = size("frames.csv") + size("steps.csv") + size("touchdown.csv");
    let (m50, m99) = percentiles(mcap_ms);
    let (c50, c99) = percentiles(csv_ms);
    println!("{}: {} bytes", mcap_path.display(), size("flight.mcap"));
    println!("csv (3 files): {csv_bytes} bytes");
    println!("write {n} times: mcap median {m50:.2} ms p99 {m99:.2} ms; csv median {c50:.2} ms p99 {c99:.2} ms");
    Ok(())
}
