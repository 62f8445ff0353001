//! The evaluation's PNG figures: PR curves of each method's worst run (paper Figs. 8–9), the
//! bias/rate trace of one traversal (Fig. 2) and the ablation summaries (Fig. 10). Text uses the
//! bundled DejaVu Sans, so no system fonts are needed.

use std::error::Error;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::vpr::metrics::PrCurve;

use super::EvalError;
use super::protocol::Condition;
use super::traversal::{TRACED_BIASES, TracePoint};

type DrawResult = Result<(), Box<dyn Error>>;

/// Line colours (matplotlib's first six).
const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(127, 127, 127),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

/// Draws into a `width × height` PNG at `path`; any backend failure names the file.
fn draw(
    path: &Path,
    width: u32,
    height: u32,
    f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> DrawResult,
) -> Result<(), EvalError> {
    let fail = |what: String| EvalError::Output {
        path: path.display().to_string(),
        what,
    };
    register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| fail("the bundled font could not be loaded".into()))?;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    f(&root).map_err(|e| fail(e.to_string()))?;
    root.present().map_err(|e| fail(e.to_string()))
}

/// One labelled PR curve.
pub struct LabelledCurve<'a> {
    /// Legend text, e.g. "Ours (run 3, R@1 0.82)".
    pub label: String,
    /// The curve.
    pub curve: &'a PrCurve,
}

/// PR curves of several methods on one axis (points with undefined precision are skipped).
pub fn pr_curves(path: &Path, title: &str, curves: &[LabelledCurve<'_>]) -> Result<(), EvalError> {
    draw(path, 800, 640, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..1.0, 0f64..1.02)?;
        chart
            .configure_mesh()
            .x_desc("recall")
            .y_desc("precision")
            .draw()?;
        for (i, c) in curves.iter().enumerate() {
            let points: Vec<(f64, f64)> = c
                .curve
                .recall
                .iter()
                .zip(&c.curve.precision)
                .filter(|(_, p)| p.is_finite())
                .map(|(&r, &p)| (r, p))
                .collect();
            let col = colour(i);
            chart
                .draw_series(LineSeries::new(points, col.stroke_width(2)))?
                .label(c.label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], col));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    })
}

/// Log-axis range holding every positive finite value, padded by a factor 2.
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        1.0..10.0
    } else {
        lo / 2.0..hi * 2.0
    }
}

/// The paper's Fig. 2 for each of `panels` (title, trace), side by side: bias currents above,
/// event rate with the controller's band below.
pub fn traces(path: &Path, panels: &[(String, &[TracePoint])]) -> Result<(), EvalError> {
    let width = 700 * panels.len().max(1) as u32;
    draw(path, width, 860, |root| {
        let columns = root.split_evenly((1, panels.len().max(1)));
        for ((title, trace), area) in panels.iter().zip(&columns) {
            trace_panel(area, title, trace)?;
        }
        Ok(())
    })
}

fn trace_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    trace: &[TracePoint],
) -> DrawResult {
    let t_end = trace.last().map_or(1.0, |p| p.t_s).max(0.3);
    let (top, bottom) = area.split_vertically(430);
    let range = log_range(trace.iter().flat_map(|p| p.currents_a));
    let mut chart = ChartBuilder::on(&top)
        .caption(format!("{title}: bias currents"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(72)
        .build_cartesian_2d(0f64..t_end, range.log_scale())?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("current (A)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    for (i, b) in TRACED_BIASES.iter().enumerate() {
        let col = colour(i);
        chart
            .draw_series(LineSeries::new(
                trace.iter().map(|p| (p.t_s, p.currents_a[i])),
                col.stroke_width(2),
            ))?
            .label(b.name())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], col));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    let band = trace.iter().rev().find_map(|p| p.band_hz);
    let range = log_range(
        trace
            .iter()
            .map(|p| p.rate_hz)
            .chain(band.into_iter().flat_map(|(a, b)| [a, b])),
    );
    let mut chart = ChartBuilder::on(&bottom)
        .caption("event rate (300 ms windows) and band", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(72)
        .build_cartesian_2d(0f64..t_end, range.log_scale())?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("events/s")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    chart.draw_series(LineSeries::new(
        trace.iter().map(|p| (p.t_s, p.rate_hz)),
        BLACK.stroke_width(2),
    ))?;
    if let Some((lo, hi)) = band {
        for edge in [lo, hi] {
            chart.draw_series(LineSeries::new([(0.0, edge), (t_end, edge)], RED))?;
        }
    }
    Ok(())
}

/// One series of an ablation figure: a label and the mean Recall@1 per query condition (paper
/// order low, medium, high), with the spread (min, max) over repetitions.
pub struct AblationSeries {
    /// Legend text.
    pub label: String,
    /// (mean, min, max) Recall@1 for low, medium and high brightness queries.
    pub recall_1: [(f64, f64, f64); 3],
}

/// Fig. 10: mean Recall@1 against the query condition, one line per variant, whiskers from the
/// worst to the best repetition.
pub fn ablation(path: &Path, title: &str, series: &[AblationSeries]) -> Result<(), EvalError> {
    draw(path, 800, 560, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.3f64..2.3, 0f64..1.02)?;
        chart
            .configure_mesh()
            .x_labels(3)
            .x_label_formatter(&|x| {
                let i = x.round() as usize;
                Condition::ALL
                    .get(i)
                    .filter(|_| (x - i as f64).abs() < 0.01)
                    .map_or(String::new(), |c| format!("{} query", c.name()))
            })
            .y_desc("Recall@1 (high-brightness reference)")
            .draw()?;
        let n = series.len().max(1) as f64;
        for (i, s) in series.iter().enumerate() {
            let col = colour(i);
            let dx = (i as f64 - (n - 1.0) / 2.0) * 0.06;
            let points: Vec<(f64, f64)> = s
                .recall_1
                .iter()
                .enumerate()
                .map(|(k, m)| (k as f64 + dx, m.0))
                .collect();
            chart
                .draw_series(LineSeries::new(points.clone(), col.stroke_width(2)))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], col));
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, col.filled())))?;
            chart.draw_series(s.recall_1.iter().enumerate().map(|(k, m)| {
                let x = k as f64 + dx;
                PathElement::new([(x, m.1), (x, m.2)], col.stroke_width(1))
            }))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_are_written_as_png() {
        let dir = std::env::temp_dir().join(format!("fastslow-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let curve = PrCurve {
            thresholds: vec![0.0, 0.5, 1.0],
            precision: vec![f64::NAN, 0.9, 0.6],
            recall: vec![0.0, 0.4, 0.6],
        };
        let p = dir.join("pr.png");
        pr_curves(
            &p,
            "test",
            &[LabelledCurve {
                label: "a".into(),
                curve: &curve,
            }],
        )
        .unwrap();
        let point = TracePoint {
            t_s: 0.3,
            rate_hz: 1e6,
            currents_a: [1e-12, 1e-9, 1e-10, 1e-7, 1e-8],
            fine: [1; 5],
            band_hz: Some((5e5, 2.5e6)),
        };
        let t = dir.join("trace.png");
        traces(
            &t,
            &[("x".into(), &[point, TracePoint { t_s: 0.6, ..point }][..])],
        )
        .unwrap();
        let a = dir.join("ablation.png");
        ablation(
            &a,
            "t",
            &[AblationSeries {
                label: "n".into(),
                recall_1: [(0.5, 0.4, 0.6), (0.7, 0.7, 0.7), (0.9, 0.8, 1.0)],
            }],
        )
        .unwrap();
        for f in [p, t, a] {
            let bytes = std::fs::read(&f).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
            assert!(
                bytes.len() > 2000,
                "{} is {} bytes",
                f.display(),
                bytes.len()
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
        // A directory that does not exist names the file.
        let bad = Path::new("/nonexistent-dir/pr.png");
        let e = pr_curves(bad, "x", &[]).unwrap_err().to_string();
        assert!(e.contains("/nonexistent-dir/pr.png"), "{e}");
    }
}
