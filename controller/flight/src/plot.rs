//! Time plots of a flight like the thesis's figures 5-3 (hover), 5-5 (static landing)
//! and 5-9 (moving landing): x, y, z and yaw of the camera in T against time, each with
//! the moire estimate (dots, valid frames only), the truth and the setpoint, and the
//! valid flag underneath. PNG and SVG. Text uses an embedded DejaVu Sans through
//! plotters' `ab_glyph`, so plots render the same on a machine without system fonts.

use crate::log::FlightLog;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use thiserror::Error;

/// The font every plot's text uses: perf's copy (see perf/assets/DejaVuSans-LICENSE.txt).
static FONT: &[u8] = include_bytes!("../../../perf/assets/DejaVuSans.ttf");
const FONT_NAME: &str = "sans-serif";
const SIZE: (u32, u32) = (1400, 1500);

#[derive(Debug, Error)]
pub enum PlotError {
    #[error("the embedded plot font could not be loaded")]
    Font,
    #[error("nothing to plot: the log has no controller steps")]
    Empty,
    #[error("cannot draw {path}: {why}")]
    Draw { path: PathBuf, why: String },
}

fn register_font() -> Result<(), PlotError> {
    static OK: OnceLock<bool> = OnceLock::new();
    let ok = *OK
        .get_or_init(|| plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT).is_ok());
    ok.then_some(()).ok_or(PlotError::Font)
}

/// One panel: a quantity of the truth, the estimate and the setpoint.
struct Panel {
    label: &'static str,
    truth: Vec<(f64, f64)>,
    estimate: Vec<(f64, f64)>,
    setpoint: Vec<(f64, f64)>,
}

fn panels(log: &FlightLog) -> Vec<Panel> {
    let t = |ns: u64| ns as f64 * 1e-9;
    let axis = |label: &'static str, k: usize| Panel {
        label,
        truth: log
            .steps
            .iter()
            .map(|s| (t(s.t_ns), s.truth.position[k]))
            .collect(),
        estimate: log
            .frames
            .iter()
            .filter_map(|f| f.estimate.map(|p| (t(f.t_ns), p.position[k])))
            .collect(),
        setpoint: log
            .steps
            .iter()
            .map(|s| (t(s.t_ns), s.setpoint[k]))
            .collect(),
    };
    let yaw_deg = |p: &estimator::Pose| p.rpy().2.to_degrees();
    vec![
        axis("x (m)", 0),
        axis("y (m)", 1),
        axis("z (m)", 2),
        Panel {
            label: "yaw (deg)",
            truth: log
                .steps
                .iter()
                .map(|s| (t(s.t_ns), yaw_deg(&s.truth)))
                .collect(),
            estimate: log
                .frames
                .iter()
                .filter_map(|f| f.estimate.map(|p| (t(f.t_ns), yaw_deg(&p))))
                .collect(),
            setpoint: log
                .steps
                .iter()
                .map(|s| (t(s.t_ns), s.yaw_setpoint.to_degrees()))
                .collect(),
        },
    ]
}

/// Range of the values with a margin, never empty.
fn range(series: &[&[(f64, f64)]]) -> (f64, f64) {
    let (lo, hi) = series
        .iter()
        .flat_map(|s| s.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, log: &FlightLog) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let title = format!(
        "{} flight, seed {}{}: moire estimate, truth and setpoint (camera in T)",
        log.config.scenario.name(),
        log.config.seed,
        if log.config.faults { ", faults" } else { "" }
    );
    let root = root.titled(&title, (FONT_NAME, 26)).map_err(|x| e(&x))?;
    let t_end = log.flown_s.max(0.1);
    let areas = root.split_evenly((5, 1));
    for (area, p) in areas.iter().zip(panels(log)) {
        let (lo, hi) = range(&[&p.truth, &p.estimate, &p.setpoint]);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..t_end, lo..hi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .y_desc(p.label)
            .x_desc("t (s)")
            .label_style((FONT_NAME, 15))
            .axis_desc_style((FONT_NAME, 17))
            .draw()
            .map_err(|x| e(&x))?;
        chart
            .draw_series(LineSeries::new(
                p.setpoint.iter().copied(),
                BLACK.stroke_width(2),
            ))
            .map_err(|x| e(&x))?
            .label("setpoint")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(
                p.truth.iter().copied(),
                BLUE.stroke_width(2),
            ))
            .map_err(|x| e(&x))?
            .label("truth")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        chart
            .draw_series(
                p.estimate
                    .iter()
                    .map(|&(x, y)| Circle::new((x, y), 2, RED.filled())),
            )
            .map_err(|x| e(&x))?
            .label("moire estimate")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, RED.filled()));
        chart
            .configure_series_labels()
            .label_font((FONT_NAME, 14))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|x| e(&x))?;
    }
    // The valid flag under the four panels.
    let mut chart = ChartBuilder::on(&areas[4])
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..t_end, -0.2..1.2)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .y_desc("valid")
        .x_desc("t (s)")
        .y_labels(2)
        .label_style((FONT_NAME, 15))
        .axis_desc_style((FONT_NAME, 17))
        .draw()
        .map_err(|x| e(&x))?;
    let flag: Vec<(f64, f64)> = log
        .frames
        .iter()
        .map(|f| (f.t_ns as f64 * 1e-9, if f.valid() { 1.0 } else { 0.0 }))
        .collect();
    chart
        .draw_series(LineSeries::new(flag, GREEN.stroke_width(2)))
        .map_err(|x| e(&x))?;
    if let Some(td) = log.touchdown {
        let t = td.t_ns as f64 * 1e-9;
        chart
            .draw_series(LineSeries::new(
                [(t, -0.2), (t, 1.2)],
                MAGENTA.stroke_width(2),
            ))
            .map_err(|x| e(&x))?;
    }
    Ok(())
}

/// Writes `dir/flight.png` and `dir/flight.svg`; returns their paths.
pub fn plot_flight(log: &FlightLog, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    if log.steps.is_empty() {
        return Err(PlotError::Empty);
    }
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|x| PlotError::Draw {
        path: dir.to_path_buf(),
        why: x.to_string(),
    })?;
    let png = dir.join("flight.png");
    let svg = dir.join("flight.svg");
    let fail = |path: &Path| {
        let path = path.to_path_buf();
        move |why: String| PlotError::Draw { path, why }
    };
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        draw(&root, log).map_err(fail(&png))?;
        root.present().map_err(|x| fail(&png)(x.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw(&root, log).map_err(fail(&svg))?;
        root.present().map_err(|x| fail(&svg)(x.to_string()))?;
    }
    Ok(vec![png, svg])
}
