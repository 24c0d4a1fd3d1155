//! Many seeds of one flight: each seed changes the wind, the fault schedule, the
//! sensor noise and the reference noise; the aggregate answers the questions a bar is
//! about (worst touchdown, any landing off the surface, worst hover, any blind descent).

use crate::config::FlightConfig;
use crate::fly::{fly, FlightError, Progress};
use crate::log::FlightLog;
use crate::summary::{Summary, SummaryOptions};
use std::fmt::{self, Write as _};

/// Where a sweep is: the flight under way (index, seed) and its progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepProgress {
    pub index: usize,
    pub count: usize,
    pub seed: u64,
    pub flight: Progress,
}

/// The aggregate of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Aggregate {
    pub flights: usize,
    /// Flights with a touchdown, and of those, on the surface.
    pub touched_down: usize,
    pub on_surface: usize,
    /// Flights that landed inside the scenario's bar.
    pub within_bar: usize,
    pub max_touchdown_error_m: Option<f64>,
    pub mean_touchdown_error_m: Option<f64>,
    /// Hover RMS, the largest axis of each flight: mean and max over the flights.
    pub mean_hover_rms_m: Option<f64>,
    pub max_hover_rms_m: Option<f64>,
    pub min_valid_fraction: f64,
    pub total_descents_while_lost: usize,
    pub max_gross_poses: usize,
}

/// Per-seed summaries and their aggregate.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepReport {
    pub summaries: Vec<Summary>,
    pub aggregate: Aggregate,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

impl Aggregate {
    pub fn of(summaries: &[Summary]) -> Self {
        let tds: Vec<_> = summaries.iter().filter_map(|s| s.touchdown).collect();
        let errs: Vec<f64> = tds.iter().map(|t| t.error.norm()).collect();
        let hover: Vec<f64> = summaries
            .iter()
            .filter_map(|s| s.hover_rms.map(|r| r.max()))
            .collect();
        Self {
            flights: summaries.len(),
            touched_down: tds.len(),
            on_surface: tds.iter().filter(|t| t.on_surface).count(),
            within_bar: tds.iter().filter(|t| t.within_bar == Some(true)).count(),
            max_touchdown_error_m: max(&errs),
            mean_touchdown_error_m: mean(&errs),
            mean_hover_rms_m: mean(&hover),
            max_hover_rms_m: max(&hover),
            min_valid_fraction: summaries
                .iter()
                .map(|s| s.valid_fraction)
                .fold(1.0, f64::min),
            total_descents_while_lost: summaries.iter().map(|s| s.descents_while_lost).sum(),
            max_gross_poses: summaries
                .iter()
                .map(|s| s.accuracy.gross)
                .max()
                .unwrap_or(0),
        }
    }
}

/// Flies `base` once per seed, in order.
pub fn sweep(
    base: &FlightConfig,
    seeds: &[u64],
    progress: impl FnMut(&SweepProgress),
) -> Result<SweepReport, FlightError> {
    sweep_with_logs(base, seeds, progress, |_| Ok::<(), FlightError>(()))
}

/// [`sweep`], handing each flight's log to `on_log` before it is dropped (to write
/// it): a sweep keeps only the summaries, so its memory does not grow with the seeds.
pub fn sweep_with_logs<E: From<FlightError>>(
    base: &FlightConfig,
    seeds: &[u64],
    mut progress: impl FnMut(&SweepProgress),
    mut on_log: impl FnMut(&FlightLog) -> Result<(), E>,
) -> Result<SweepReport, E> {
    let opts = SummaryOptions::for_scenario(base.scenario);
    let mut summaries = Vec::with_capacity(seeds.len());
    for (index, &seed) in seeds.iter().enumerate() {
        let cfg = base.with_seed(seed);
        let log = fly(&cfg, |p| {
            progress(&SweepProgress {
                index,
                count: seeds.len(),
                seed,
                flight: *p,
            })
        })?;
        summaries.push(Summary::from_log(&log, opts));
        on_log(&log)?;
    }
    let aggregate = Aggregate::of(&summaries);
    Ok(SweepReport {
        summaries,
        aggregate,
    })
}

fn mm(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{:.2}", x * 1e3))
}

impl fmt::Display for SweepReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "{:>6} {:>9} {:>8} {:>8} {:>9} {:>7} {:>8} {:>6}",
            "seed", "td (mm)", "surface", "bar", "hover mm", "valid%", "blind dn", "gross"
        );
        for s in &self.summaries {
            let td = s.touchdown;
            let _ = writeln!(
                t,
                "{:>6} {:>9} {:>8} {:>8} {:>9} {:>7.1} {:>8} {:>6}",
                s.seed,
                mm(td.map(|t| t.error.norm())),
                td.map_or("-", |t| if t.on_surface { "yes" } else { "NO" }),
                td.and_then(|t| t.within_bar)
                    .map_or("-", |ok| if ok { "met" } else { "MISSED" }),
                mm(s.hover_rms.map(|r| r.max())),
                100.0 * s.valid_fraction,
                s.descents_while_lost,
                s.accuracy.gross,
            );
        }
        let a = &self.aggregate;
        let _ = writeln!(
            t,
            "flights {}: touched down {}, on the surface {}, within the bar {}",
            a.flights, a.touched_down, a.on_surface, a.within_bar
        );
        let _ = writeln!(
            t,
            "touchdown error mean {} mm, max {} mm; hover RMS (worst axis) mean {} mm, max {} mm",
            mm(a.mean_touchdown_error_m),
            mm(a.max_touchdown_error_m),
            mm(a.mean_hover_rms_m),
            mm(a.max_hover_rms_m)
        );
        let _ = writeln!(
            t,
            "lowest valid fraction {:.1} %, descents while lost {}, most poses > 1 cm off in a flight {}",
            100.0 * a.min_valid_fraction,
            a.total_descents_while_lost,
            a.max_gross_poses
        );
        f.write_str(&t)
    }
}
