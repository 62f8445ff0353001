//! `fastslow sim`: run the bias-aware DAVIS346 simulator along its corridor and print the event
//! rate of every 300 ms window (the fast-and-slow controller's window).

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::Args as ClapArgs;
use fastslow::davis346::bias::NamedBiasSet;
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::world::WallImage;
use fastslow::sim::{Brightness, SimConfig, Simulator, WorldSource};

/// Rate window of the printed table, µs (the paper's τ = 300 ms).
const WINDOW_US: u64 = 300_000;

/// Arguments of `fastslow sim`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Scene light: high, medium or low (the paper's aperture settings).
    #[arg(long, default_value = "high")]
    brightness: String,
    /// Simulated camera time, seconds.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Bias set at start: jaer (the paper's default parameters), paper-init or libcaer.
    #[arg(long, default_value = "jaer")]
    biases: String,
    /// Seed of the corridor's appearance (same seed, same places).
    #[arg(long, default_value_t = 1)]
    world_seed: u64,
    /// Seed of this traversal's nuisance: speed profile, lateral offset, flicker, noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Nominal speed, m/s.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Drive at exactly --speed (no speed changes or stops).
    #[arg(long)]
    constant_speed: bool,
    /// Route length, metres.
    #[arg(long, default_value_t = 100.0)]
    route_m: f64,
    /// PNG whose content papers the corridor walls instead of the procedural world.
    #[arg(long)]
    image: Option<PathBuf>,
    /// Write every event as CSV `t_us,x,y,p` to this file.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `fastslow sim`: prints `t_s,rate_hz,position_m` per window (t_s = window end).
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 1e5) {
        anyhow::bail!("--seconds {} must be in (0, 100000]", args.seconds);
    }
    let brightness: Brightness = args.brightness.parse()?;
    let biases = args.biases.parse::<NamedBiasSet>()?.biases();
    let world = match &args.image {
        Some(path) => WorldSource::Image(Arc::new(WallImage::load_png(path)?)),
        None => WorldSource::Procedural,
    };
    let config = SimConfig {
        world_seed: args.world_seed,
        noise_seed: args.seed,
        brightness,
        speed_mps: args.speed,
        speed_profile: if args.constant_speed {
            SpeedProfile::Constant
        } else {
            SpeedProfile::Varied
        },
        route_length_m: args.route_m,
        biases,
        world,
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(config)?;
    let mut events_out = match &args.out {
        Some(path) => {
            let f = std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "t_us,x,y,p")?;
            Some((w, path))
        }
        None => None,
    };
    let end_us = (args.seconds * 1e6).round() as u64;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "t_s,rate_hz,position_m")?;
    let mut batch = Vec::new();
    let mut t = 0;
    while t < end_us {
        let t1 = (t + WINDOW_US).min(end_us);
        batch.clear();
        sim.run_until(t1, &mut batch);
        let rate_hz = batch.len() as f64 / ((t1 - t) as f64 * 1e-6);
        let (pos, _) = sim.position_m(t1);
        writeln!(stdout, "{:.3},{:.0},{:.3}", t1 as f64 * 1e-6, rate_hz, pos)?;
        if let Some((w, path)) = events_out.as_mut() {
            for e in &batch {
                writeln!(w, "{},{},{},{}", e.t_us, e.x, e.y, e.polarity.bit())
                    .with_context(|| format!("writing {}", path.display()))?;
            }
        }
        t = t1;
    }
    if let Some((mut w, path)) = events_out {
        w.flush()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let s = sim.stats();
    eprintln!(
        "events: {} signal, {} shot noise, {} leak, {} hot pixel; {} noise events suppressed by refractory, {} crossings capped",
        s.signal_events,
        s.shot_noise_events,
        s.leak_events,
        s.hot_pixel_events,
        s.refractory_suppressed_noise,
        s.capped_crossings
    );
    Ok(())
}
