//! Precision–recall curve as a PNG (plotters bitmap backend). No text is drawn, so no font or
//! system library is needed: the frame spans recall 0..1 (x) and precision 0..1 (y), grey grid
//! lines every 0.1, a red line marks 99 % precision, the curve is blue.

use std::path::Path;

use plotters::prelude::*;

use crate::vpr::metrics::PrCurve;

/// The plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write PR plot: {what}")]
pub struct PlotError {
    /// Output file.
    pub path: String,
    /// Backend message.
    pub what: String,
}

/// Draws `curve` (points with NaN precision are skipped) into a `width × height` PNG at `path`.
pub fn plot_pr_curve(
    curve: &PrCurve,
    path: &Path,
    width: u32,
    height: u32,
) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.display().to_string(),
        what: e.to_string(),
    };
    let root = BitMapBackend::new(path, (width.max(16), height.max(16))).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(12)
        .build_cartesian_2d(0f64..1f64, 0f64..1.02f64)
        .map_err(|e| err(&e))?;
    let grey = RGBColor(220, 220, 220);
    for k in 0..=10 {
        let v = f64::from(k) / 10.0;
        chart
            .draw_series(LineSeries::new([(v, 0.0), (v, 1.0)], grey))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new([(0.0, v), (1.0, v)], grey))
            .map_err(|e| err(&e))?;
    }
    chart
        .draw_series(LineSeries::new([(0.0, 0.99), (1.0, 0.99)], RED))
        .map_err(|e| err(&e))?;
    let frame = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)];
    chart
        .draw_series(LineSeries::new(frame, BLACK))
        .map_err(|e| err(&e))?;
    let points: Vec<(f64, f64)> = curve
        .recall
        .iter()
        .zip(&curve.precision)
        .filter(|(r, p)| r.is_finite() && p.is_finite())
        .map(|(&r, &p)| (r, p))
        .collect();
    chart
        .draw_series(LineSeries::new(points, BLUE.stroke_width(2)))
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png() {
        let curve = PrCurve {
            thresholds: vec![0.1, 0.2, 0.3],
            precision: vec![f64::NAN, 1.0, 0.8],
            recall: vec![0.0, 0.5, 1.0],
        };
        let path = std::env::temp_dir().join(format!("fastslow-pr-{}.png", std::process::id()));
        plot_pr_curve(&curve, &path, 320, 240).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        std::fs::remove_file(&path).unwrap();
        assert!(plot_pr_curve(&curve, Path::new("/nonexistent/dir/pr.png"), 32, 32).is_err());
    }
}
