//! The classic HdrHistogram percentile-distribution plot, as PNG and SVG.
//!
//! x is the percentile on a "1/(1-p)" log axis (0%, 90%, 99%, 99.9%, ... evenly
//! spaced), y the value at that percentile: the tail of a latency distribution, which
//! a mean or a histogram of bins hides, reads off directly. The PNG's text uses an
//! embedded DejaVu Sans (plotters' `ab_glyph`), so the plot renders the same on a
//! machine without fontconfig or any system font.

use hdrhistogram::Histogram;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// The font every plot's text uses, embedded (see assets/DejaVuSans-LICENSE.txt).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FONT_NAME: &str = "sans-serif";

/// One line of the plot.
pub struct Series<'a> {
    pub label: String,
    pub histogram: &'a Histogram<u64>,
}

/// Titles and units of one plot.
pub struct PlotSpec<'a> {
    pub title: &'a str,
    /// y axis label, with its unit.
    pub y_label: &'a str,
    /// Histogram value per y-axis unit (1000 when ns are drawn in us).
    pub value_per_unit: f64,
    /// The y unit's name, for the legend ("us", "mm").
    pub unit: &'a str,
}

/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("nothing to plot: every histogram is empty")]
    Empty,
    #[error("the embedded plot font could not be loaded")]
    Font,
    #[error("drawing {path}: {why}")]
    Draw { path: String, why: String },
}

/// Registers the embedded font as plotters' "sans-serif". Plotting code of other crates
/// in the same binary (criterion's reports) needs it too: with plotters' `ab_glyph`
/// feature, which this crate enables for the whole build, no system font is looked up.
pub fn register_font() -> Result<(), PlotError> {
    static REGISTER: Once = Once::new();
    let mut ok = true;
    REGISTER.call_once(|| {
        ok = plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT).is_ok();
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// (x = 1/(1-p), y) points of a histogram's percentile distribution, HdrHistogram's
/// output with 5 ticks per halving of the distance to 100%; the last point (p = 1)
/// is placed at `x_max`.
pub fn percentile_points(h: &Histogram<u64>, value_per_unit: f64, x_max: f64) -> Vec<(f64, f64)> {
    let mut pts = Vec::new();
    for v in h.iter_quantiles(5) {
        let p = v.quantile_iterated_to();
        let x = if p >= 1.0 {
            x_max
        } else {
            (1.0 / (1.0 - p)).min(x_max)
        };
        pts.push((x, v.value_iterated_to() as f64 / value_per_unit));
    }
    pts
}

/// The percentile a "1/(1-p)" axis value stands for, as a label ("99.9%").
pub fn percentile_label(x: f64) -> String {
    if x <= 1.0 {
        return "0%".to_string();
    }
    let p = 100.0 * (1.0 - 1.0 / x);
    let decimals = (x.log10().round() as i32 - 2).max(0) as usize;
    format!("{p:.decimals$}%")
}

/// Right end of the x axis: the next power of ten at or above the largest sample count
/// (the finest percentile the data can resolve), at least 100 (99%).
pub fn x_axis_max<'a>(hists: impl IntoIterator<Item = &'a Histogram<u64>>) -> f64 {
    let n = hists
        .into_iter()
        .map(|h| h.len())
        .max()
        .unwrap_or(0)
        .max(100);
    10f64.powi((n as f64).log10().ceil() as i32)
}

/// Draws the plot to `png` (1280x800) and `svg`.
pub fn percentile_plot(
    series: &[Series],
    spec: &PlotSpec,
    png: &Path,
    svg: &Path,
) -> Result<(), PlotError> {
    let series: Vec<&Series> = series.iter().filter(|s| !s.histogram.is_empty()).collect();
    if series.is_empty() {
        return Err(PlotError::Empty);
    }
    register_font()?;
    let err = |path: &Path| {
        let path = path.display().to_string();
        move |why: String| PlotError::Draw { path, why }
    };
    {
        let root = BitMapBackend::new(png, (1280, 800)).into_drawing_area();
        draw(&root, &series, spec).map_err(err(png))?;
        root.present().map_err(|e| err(png)(e.to_string()))?;
    }
    {
        let root = SVGBackend::new(svg, (1280, 800)).into_drawing_area();
        draw(&root, &series, spec).map_err(err(svg))?;
        root.present().map_err(|e| err(svg)(e.to_string()))?;
    }
    Ok(())
}

/// Line colours, distinguishable and printable.
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[&Series],
    spec: &PlotSpec,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let x_max = x_axis_max(series.iter().map(|s| s.histogram));
    let curves: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| percentile_points(s.histogram, spec.value_per_unit, x_max))
        .collect();
    let y_max = curves
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(0.0f64, f64::max)
        .max(1e-9)
        * 1.08;
    let mut chart = ChartBuilder::on(root)
        .caption(spec.title, (FONT_NAME, 30))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d((1.0..x_max).log_scale(), 0.0..y_max)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc(spec.y_label)
        .x_label_formatter(&|x| percentile_label(*x))
        .y_label_formatter(&|y| format!("{y}"))
        .label_style((FONT_NAME, 18))
        .axis_desc_style((FONT_NAME, 22))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for (i, (s, pts)) in series.iter().zip(&curves).enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let max = s.histogram.max() as f64 / spec.value_per_unit;
        let label = format!(
            "{} (n={}, max {:.4} {})",
            s.label,
            s.histogram.len(),
            max,
            spec.unit
        );
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT_NAME, 18))
        .draw()
        .map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::{new_histogram, record};

    #[test]
    fn the_axis_reads_as_percentiles() {
        assert_eq!(percentile_label(1.0), "0%");
        assert_eq!(percentile_label(10.0), "90%");
        assert_eq!(percentile_label(100.0), "99%");
        assert_eq!(percentile_label(1000.0), "99.9%");
        assert_eq!(percentile_label(1e5), "99.999%");
    }

    #[test]
    fn points_follow_the_distribution() {
        // 1..=10000 us uniform: at x = 1/(1-p) the value is p * 10 ms.
        let mut h = new_histogram();
        for us in 1..=10_000u64 {
            record(&mut h, us * 1_000);
        }
        let pts = percentile_points(&h, 1_000.0, 1e5);
        assert!(pts.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
        for &(x, y_us) in &pts[..pts.len() - 1] {
            let p = 1.0 - 1.0 / x;
            assert!(
                (y_us - p * 10_000.0).abs() <= 10_000.0 * 2e-3 + 1.0,
                "{x} {y_us}"
            );
        }
        let last = pts.last().unwrap();
        assert_eq!(last.0, 1e5);
        assert!((last.1 - 10_000.0).abs() < 10.0);
    }

    #[test]
    fn writes_png_and_svg_and_refuses_empty_input() {
        let dir = tempfile::tempdir().unwrap();
        let (png, svg) = (dir.path().join("p.png"), dir.path().join("p.svg"));
        let spec = PlotSpec {
            title: "t",
            y_label: "latency (us)",
            value_per_unit: 1e3,
            unit: "us",
        };
        let empty = new_histogram();
        let s = [Series {
            label: "e".into(),
            histogram: &empty,
        }];
        assert!(matches!(
            percentile_plot(&s, &spec, &png, &svg),
            Err(PlotError::Empty)
        ));
        let mut h = new_histogram();
        for v in 1..1000 {
            record(&mut h, v * 997);
        }
        let s = [Series {
            label: "stage".into(),
            histogram: &h,
        }];
        percentile_plot(&s, &spec, &png, &svg).unwrap();
        let png_bytes = std::fs::read(&png).unwrap();
        assert_eq!(&png_bytes[..8], b"\x89PNG\r\n\x1a\n");
        let svg_text = std::fs::read_to_string(&svg).unwrap();
        assert!(svg_text.contains("<svg") && svg_text.contains("99.9%"));
    }
}
