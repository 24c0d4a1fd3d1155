//! Figures of merit of a flight, computed from its log against the simulator's truth:
//! hover RMS to the setpoint, touchdown error to the commanded point, valid fraction,
//! tilt, mode changes, the estimator's accuracy in flight, and the safety check that
//! the setpoint never went down while the target was lost (judged from the frames'
//! delivery times, not from the controller's own idea of being lost).

use crate::config::ScenarioKind;
use crate::log::FlightLog;
use controller::Mode;
use estimator::score::{errors, tilt, WRONG_BEYOND};
use nalgebra::{Vector2, Vector3};
use std::fmt::{self, Write as _};

/// How a summary reads a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SummaryOptions {
    /// Hover RMS counts from this long after the first entry into Hover, s.
    pub settle_s: f64,
}

impl SummaryOptions {
    /// 5 s for the hover; 1.5 s for the landings, whose plan hovers 3 s before descending.
    pub fn for_scenario(kind: ScenarioKind) -> Self {
        Self {
            settle_s: if kind.lands() { 1.5 } else { 5.0 },
        }
    }
}

/// Touchdown figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TouchdownSummary {
    pub t_s: f64,
    /// Truth camera xy at contact minus the commanded point, metres.
    pub error: Vector2<f64>,
    pub on_surface: bool,
    /// The scenario's bar and whether the error is inside it (and on the surface).
    pub bar_m: Option<f64>,
    pub within_bar: Option<bool>,
    pub vertical_speed: f64,
    pub horizontal_speed: f64,
    pub target_in_view_throughout: bool,
}

/// The estimator against truth over the valid frames: x, y, z (m), roll, pitch, yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accuracy {
    pub valid: usize,
    pub rms: [f64; 6],
    pub max_abs: [f64; 6],
    /// Valid poses beyond the sub-millimetre bars of `estimator::score::WRONG_BEYOND`.
    pub beyond_bars: usize,
    /// Valid poses more than 1 cm off: would mislead the controller.
    pub gross: usize,
}

/// See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub scenario: ScenarioKind,
    pub seed: u64,
    pub faults: bool,
    pub added_latency_ms: f64,
    pub flown_s: f64,
    pub frames: usize,
    pub valid_fraction: f64,
    /// Good (unfaulted) frames that gave no pose.
    pub good_refused: usize,
    /// Per-axis RMS of truth camera position minus setpoint in Hover, metres.
    pub hover_rms: Option<Vector3<f64>>,
    pub hover_samples: usize,
    pub touchdown: Option<TouchdownSummary>,
    /// Largest tilt of the optical axis from straight down before contact, rad.
    pub max_tilt: f64,
    /// (time s, mode entered), the first entry included.
    pub mode_changes: Vec<(f64, Mode)>,
    /// Periods after the first valid pose with none delivered for the lost timeout.
    pub lost_episodes: usize,
    /// Controller steps with the target lost and the z setpoint below the previous
    /// step's: must be 0 (never descend blind).
    pub descents_while_lost: usize,
    /// Largest fall of the true camera height below where it was when the target was
    /// lost, over each lost period, metres.
    pub max_sink_while_lost: f64,
    pub accuracy: Accuracy,
    pub final_mode: Option<Mode>,
}

fn accuracy(log: &FlightLog) -> Accuracy {
    let mut sum = [0.0; 6];
    let mut max_abs = [0.0f64; 6];
    let (mut n, mut beyond, mut gross) = (0usize, 0usize, 0usize);
    for f in &log.frames {
        let Some(est) = f.estimate else { continue };
        let e = errors(&est, &f.truth);
        n += 1;
        for k in 0..6 {
            sum[k] += e[k] * e[k];
            max_abs[k] = max_abs[k].max(e[k].abs());
        }
        beyond += usize::from(e.iter().zip(WRONG_BEYOND).any(|(x, b)| x.abs() > b));
        gross += usize::from(e[..3].iter().any(|x| x.abs() > 0.01));
    }
    let rms = sum.map(|s| if n > 0 { (s / n as f64).sqrt() } else { 0.0 });
    Accuracy {
        valid: n,
        rms,
        max_abs,
        beyond_bars: beyond,
        gross,
    }
}

impl Summary {
    pub fn from_log(log: &FlightLog, opts: SummaryOptions) -> Self {
        let c = &log.config;
        let frames = log.frames.len();
        let valid = log.frames.iter().filter(|f| f.valid()).count();
        let good_refused = log
            .frames
            .iter()
            .filter(|f| f.source.is_good() && !f.valid())
            .count();
        let contact_ns = log.touchdown.map_or(u64::MAX, |t| t.t_ns);

        let mut mode_changes: Vec<(f64, Mode)> = Vec::new();
        for s in &log.steps {
            if mode_changes.last().is_none_or(|(_, m)| *m != s.mode) {
                mode_changes.push((s.t_ns as f64 * 1e-9, s.mode));
            }
        }
        let hover_from = mode_changes
            .iter()
            .find(|(_, m)| *m == Mode::Hover)
            .map(|(t, _)| t + opts.settle_s);
        let (mut acc, mut hover_samples) = (Vector3::zeros(), 0usize);
        if let Some(from) = hover_from {
            for s in log
                .steps
                .iter()
                .filter(|s| s.mode == Mode::Hover && s.t_ns as f64 * 1e-9 >= from)
            {
                acc += (s.truth.position - s.setpoint).map(|e| e * e);
                hover_samples += 1;
            }
        }
        let hover_rms = (hover_samples > 0).then(|| (acc / hover_samples as f64).map(f64::sqrt));

        let max_tilt = log
            .steps
            .iter()
            .filter(|s| s.t_ns < contact_ns)
            .map(|s| tilt(&s.truth))
            .fold(0.0, f64::max);

        // Lost: after the first valid pose, none delivered within the lost timeout.
        let mut delivered: Vec<(u64, u64)> = log
            .frames
            .iter()
            .filter(|f| f.valid())
            .map(|f| (f.delivered_ns, f.t_ns))
            .collect();
        delivered.sort_unstable();
        let timeout_ns = (log.lost_timeout_s * 1e9) as u64;
        let (mut next, mut newest) = (0usize, None::<u64>);
        let (mut lost_episodes, mut descents, mut max_sink) = (0usize, 0usize, 0.0f64);
        let mut lost_at_z: Option<f64> = None;
        let mut prev_sp_z: Option<f64> = None;
        for s in log.steps.iter().filter(|s| s.t_ns < contact_ns) {
            while next < delivered.len() && delivered[next].0 <= s.t_ns {
                newest = Some(newest.map_or(delivered[next].1, |n: u64| n.max(delivered[next].1)));
                next += 1;
            }
            let lost = newest.is_some_and(|n| s.t_ns.saturating_sub(n) > timeout_ns);
            if lost {
                let z0 = *lost_at_z.get_or_insert_with(|| {
                    lost_episodes += 1;
                    s.truth.position.z
                });
                max_sink = max_sink.max(z0 - s.truth.position.z);
                if prev_sp_z.is_some_and(|p| s.setpoint.z < p - 1e-9) {
                    descents += 1;
                }
            } else {
                lost_at_z = None;
            }
            prev_sp_z = Some(s.setpoint.z);
        }

        let touchdown = log.touchdown.map(|td| {
            let error = td.camera.position.xy() - log.commanded_xy();
            let bar_m = c.scenario.touchdown_bar();
            TouchdownSummary {
                t_s: td.t_ns as f64 * 1e-9,
                error,
                on_surface: td.on_surface,
                bar_m,
                within_bar: bar_m.map(|b| td.on_surface && error.norm() <= b),
                vertical_speed: td.vertical_speed,
                horizontal_speed: td.horizontal_speed,
                target_in_view_throughout: td.target_in_view_throughout,
            }
        });
        Summary {
            scenario: c.scenario,
            seed: c.seed,
            faults: c.faults,
            added_latency_ms: c.added_latency_ms,
            flown_s: log.flown_s,
            frames,
            valid_fraction: if frames > 0 {
                valid as f64 / frames as f64
            } else {
                0.0
            },
            good_refused,
            hover_rms,
            hover_samples,
            touchdown,
            max_tilt,
            mode_changes,
            lost_episodes,
            descents_while_lost: descents,
            max_sink_while_lost: max_sink,
            accuracy: accuracy(log),
            final_mode: log.steps.last().map(|s| s.mode),
        }
    }

    /// The mode sequence as text: "search 0.00 > acquire 0.02 > ...".
    pub fn modes_text(&self) -> String {
        let parts: Vec<String> = self
            .mode_changes
            .iter()
            .map(|(t, m)| format!("{} {t:.2}", format!("{m:?}").to_lowercase()))
            .collect();
        parts.join(" > ")
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut t = String::new();
        let row = |t: &mut String, k: &str, v: String| {
            let _ = writeln!(t, "  {k:<34} {v}");
        };
        let _ = writeln!(
            t,
            "flight {} seed {}{}{}",
            self.scenario.name(),
            self.seed,
            if self.faults { ", faults" } else { "" },
            if self.added_latency_ms > 0.0 {
                format!(", +{} ms latency", self.added_latency_ms)
            } else {
                String::new()
            }
        );
        row(&mut t, "flown (s)", format!("{:.2}", self.flown_s));
        row(
            &mut t,
            "frames / valid",
            format!(
                "{} / {:.1} % ({} good frames refused)",
                self.frames,
                100.0 * self.valid_fraction,
                self.good_refused
            ),
        );
        match self.hover_rms {
            Some(r) => row(
                &mut t,
                "hover RMS x / y / z (mm)",
                format!(
                    "{:.2} / {:.2} / {:.2} ({} steps)",
                    r.x * 1e3,
                    r.y * 1e3,
                    r.z * 1e3,
                    self.hover_samples
                ),
            ),
            None => row(&mut t, "hover RMS", "no settled hover".into()),
        }
        match &self.touchdown {
            Some(td) => {
                row(
                    &mut t,
                    "touchdown error |xy| (mm)",
                    format!(
                        "{:.2} (x {:+.2}, y {:+.2}) {}",
                        td.error.norm() * 1e3,
                        td.error.x * 1e3,
                        td.error.y * 1e3,
                        if td.on_surface {
                            "on the surface"
                        } else {
                            "OFF THE SURFACE"
                        }
                    ),
                );
                if let (Some(b), Some(ok)) = (td.bar_m, td.within_bar) {
                    row(
                        &mut t,
                        "touchdown bar",
                        format!("{:.0} mm: {}", b * 1e3, if ok { "met" } else { "MISSED" }),
                    );
                }
                row(&mut t, "time to land (s)", format!("{:.2}", td.t_s));
                row(
                    &mut t,
                    "contact speed down / across (m/s)",
                    format!("{:.3} / {:.3}", td.vertical_speed, td.horizontal_speed),
                );
                row(
                    &mut t,
                    "target in view to touchdown",
                    format!("{}", td.target_in_view_throughout),
                );
            }
            None if self.scenario.lands() => row(&mut t, "touchdown", "NONE".into()),
            None => {}
        }
        row(
            &mut t,
            "max tilt (deg)",
            format!("{:.2}", self.max_tilt.to_degrees()),
        );
        row(&mut t, "lost episodes", format!("{}", self.lost_episodes));
        row(
            &mut t,
            "descents while lost",
            format!(
                "{} (max sink {:.1} mm)",
                self.descents_while_lost,
                self.max_sink_while_lost * 1e3
            ),
        );
        let a = &self.accuracy;
        row(
            &mut t,
            "estimate RMS x / y / z (mm)",
            format!(
                "{:.3} / {:.3} / {:.3}",
                a.rms[0] * 1e3,
                a.rms[1] * 1e3,
                a.rms[2] * 1e3
            ),
        );
        row(
            &mut t,
            "estimate RMS roll/pitch/yaw (deg)",
            format!(
                "{:.4} / {:.4} / {:.4}",
                a.rms[3].to_degrees(),
                a.rms[4].to_degrees(),
                a.rms[5].to_degrees()
            ),
        );
        row(
            &mut t,
            "estimate max |x| / |y| / |z| (mm)",
            format!(
                "{:.3} / {:.3} / {:.3}",
                a.max_abs[0] * 1e3,
                a.max_abs[1] * 1e3,
                a.max_abs[2] * 1e3
            ),
        );
        row(
            &mut t,
            "poses beyond sub-mm bars / > 1 cm",
            format!("{} / {}", a.beyond_bars, a.gross),
        );
        row(&mut t, "modes", self.modes_text());
        f.write_str(&t)
    }
}
