//! `fastslow control`: a controller in closed loop with the simulator; one CSV line per 300 ms
//! window, a summary line, and optionally the paper's Fig. 2 as a PNG.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args as ClapArgs;
use fastslow::control::{ClosedLoop, ControllerKind, LoopRecord};
use fastslow::davis346::bias::{BiasAddress, BiasSet, CurrentModel};
use fastslow::sim::{Brightness, SimConfig, Simulator};

/// Arguments of `fastslow control`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Controller: fast-slow, fast-slow-code, fast-slow-robust, fast, slow, constant, n2, n5,
    /// n7, n10, default, rfpr, pxbw or pxth.
    #[arg(long, default_value = "fast-slow")]
    controller: String,
    /// Slow-loop N (consecutive saturated windows) for the fast-and-slow presets.
    #[arg(long)]
    n: Option<u32>,
    /// Scene brightness: high, medium or low.
    #[arg(long, default_value = "low")]
    brightness: String,
    /// Simulated seconds.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Simulator world and traversal seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the bias-and-rate figure (the paper's Fig. 2) to this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// The biases of the CSV, in column order.
const COLUMNS: [BiasAddress; 6] = [
    BiasAddress::RefrBp,
    BiasAddress::PrBp,
    BiasAddress::PrSFBp,
    BiasAddress::OnBn,
    BiasAddress::OffBn,
    BiasAddress::DiffBn,
];

/// Runs `fastslow control`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 86_400.0) {
        anyhow::bail!("--seconds must be in (0, 86400], got {}", args.seconds);
    }
    let kind: ControllerKind = args.controller.parse()?;
    let controller = kind.build(args.n)?;
    let brightness: Brightness = args.brightness.parse()?;
    // The camera starts at jAER's defaults, as in the paper; the controller writes its own
    // initial biases at t = 0.
    let device = BiasSet::jaer_defaults();
    let config = SimConfig {
        brightness,
        biases: device,
        world_seed: args.seed,
        noise_seed: args.seed,
        ..SimConfig::default()
    };
    let sim = Simulator::new(config).context("building the simulator")?;
    let mut cl = ClosedLoop::new(sim, controller, device);

    let mut out = std::io::stdout().lock();
    let header: Vec<&str> = COLUMNS.iter().map(|b| b.name()).collect();
    writeln!(out, "t_s,rate_hz,{}", header.join(","))?;
    let mut records = Vec::new();
    let mut io_error = None;
    cl.run_for((args.seconds * 1e6) as u64, |r| {
        if io_error.is_none()
            && let Err(e) = write_record(&mut out, r)
        {
            io_error = Some(e);
        }
        records.push(*r);
    });
    if let Some(e) = io_error {
        return Err(e).context("writing the CSV");
    }
    let s = cl.summary();
    let band = cl.controller().band_hz();
    writeln!(
        out,
        "# summary controller={} windows={} in_band={} fraction_in_band={:.4} band_hz={} writes={}",
        cl.controller().name(),
        s.windows,
        s.in_band,
        s.fraction_in_band(),
        band.map_or("none".to_owned(), |(lo, hi)| format!("{lo:.4e}..{hi:.4e}")),
        s.writes,
    )?;
    if let Some(path) = &args.plot {
        plot::figure(path, &records, cl.controller().name())
            .with_context(|| format!("drawing {}", path.display()))?;
    }
    Ok(())
}

fn write_record(out: &mut impl Write, r: &LoopRecord) -> std::io::Result<()> {
    write!(out, "{:.3},{:.1}", r.t_us as f64 * 1e-6, r.rate_hz)?;
    for b in COLUMNS {
        write!(out, ",{:.4e}", amps(&r.biases, b))?;
    }
    writeln!(out)
}

fn amps(biases: &BiasSet, b: BiasAddress) -> f64 {
    biases.current_amperes(b, CurrentModel::Jaer).unwrap_or(0.0)
}

/// The figure: bias currents over time above, event rate with the band below.
mod plot {
    use super::*;
    use plotters::prelude::*;
    use plotters::style::{FontStyle, register_font};

    const COLOURS: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(127, 127, 127),
    ];

    /// Log-axis range holding every positive value of `values`, padded by a factor 2.
    fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
        let (lo, hi) = values
            .filter(|v| *v > 0.0 && v.is_finite())
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if lo > hi {
            return 1.0..10.0;
        }
        lo / 2.0..hi * 2.0
    }

    pub(super) fn figure(path: &Path, records: &[LoopRecord], name: &str) -> anyhow::Result<()> {
        // The bundled DejaVu Sans: no system fonts needed.
        register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| anyhow::anyhow!("bundled font could not be loaded"))?;
        let t_end = records.last().map_or(1.0, |r| r.t_us as f64 * 1e-6);
        let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, bottom) = root.split_vertically(450);

        let bias_range = log_range(
            records
                .iter()
                .flat_map(|r| COLUMNS.iter().map(move |&b| amps(&r.biases, b))),
        );
        let mut chart = ChartBuilder::on(&top)
            .caption(format!("{name}: bias currents"), ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(0f64..t_end, bias_range.log_scale())?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("current (A)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        for (i, &b) in COLUMNS.iter().enumerate() {
            let colour = COLOURS[i];
            chart
                .draw_series(LineSeries::new(
                    records
                        .iter()
                        .map(|r| (r.t_us as f64 * 1e-6, amps(&r.biases, b))),
                    colour.stroke_width(2),
                ))?
                .label(b.name())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;

        let band = records.iter().rev().find_map(|r| r.band_hz);
        let rate_range = log_range(
            records
                .iter()
                .map(|r| r.rate_hz)
                .chain(band.into_iter().flat_map(|(a, b)| [a, b])),
        );
        let mut chart = ChartBuilder::on(&bottom)
            .caption("event rate and band", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(0f64..t_end, rate_range.log_scale())?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("events/s")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        chart.draw_series(LineSeries::new(
            records.iter().map(|r| (r.t_us as f64 * 1e-6, r.rate_hz)),
            BLACK.stroke_width(2),
        ))?;
        if let Some((lo, hi)) = band {
            for edge in [lo, hi] {
                chart.draw_series(LineSeries::new(
                    [(0.0, edge), (t_end, edge)],
                    RED.stroke_width(1),
                ))?;
            }
        }
        root.present()?;
        Ok(())
    }
}
