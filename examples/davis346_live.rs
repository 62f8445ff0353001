//! Live place recognition on a single-board computer: drive a first traversal to build the map,
//! then switch (after `--ref-seconds`, or when Enter is pressed) to query mode and print live
//! matches, the bias state and the event rate, once a second.
//!
//! ```text
//! cargo run --release --example davis346_live -- --emulated          # simulator behind the emulated camera
//! cargo run --release --example davis346_live -- --ref-seconds 30    # a real DAVIS346 on USB
//! ```
//!
//! With `--emulated` the simulator drives down a corridor behind the emulated DAVIS346 and the
//! same pipeline code runs; the simulator is slower than real time, so the emulated camera uses
//! as-fast-as-possible pacing (`--realtime` forces real-time pacing, with device drops counted).

use std::io::BufRead;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;
use fastslow::control::ControllerKind;
use fastslow::davis346::bias::{BiasAddress, CurrentModel};
use fastslow::davis346::emulated::{EmulatorConfig, Pacing};
use fastslow::davis346::usb::CameraFilter;
use fastslow::runtime::{MatcherMode, MatcherSettings, Pipeline, Placements};
use fastslow::sim::{SimConfig, Simulator};

#[derive(Debug, Parser)]
struct Args {
    /// Use the emulated camera fed by the simulator instead of a USB camera.
    #[arg(long)]
    emulated: bool,
    /// Real-time pacing for the emulated camera (default: as fast as possible).
    #[arg(long)]
    realtime: bool,
    /// Seconds of map building before switching to query mode (Enter switches earlier).
    #[arg(long, default_value_t = 20.0)]
    ref_seconds: f64,
    /// Seconds to run in total.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Controller preset.
    #[arg(long, default_value = "fast-slow")]
    controller: String,
    /// Run every thread unpinned at normal priority.
    #[arg(long)]
    unpinned: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let kind: ControllerKind = args.controller.parse()?;
    let settings = MatcherSettings {
        mode: MatcherMode::Build,
        top_k: 1,
        max_references: 4000,
        ..MatcherSettings::default()
    };
    let mut builder = Pipeline::builder().controller(kind).matcher(settings);
    if args.unpinned {
        builder = builder.placements(Placements::unpinned());
    }
    builder = if args.emulated {
        let sim = Simulator::new(SimConfig::default())?;
        let config = EmulatorConfig {
            pacing: if args.realtime {
                Pacing::RealTime
            } else {
                Pacing::AsFastAsPossible
            },
            ..EmulatorConfig::default()
        };
        builder.emulated(config, Box::new(sim))
    } else {
        builder.camera(CameraFilter::default())
    };
    let mut pipeline = builder.start()?;
    let enter = Arc::new(AtomicBool::new(false));
    {
        let enter = enter.clone();
        std::thread::spawn(move || {
            let mut line = String::new();
            // EOF (no terminal) is not Enter: only a line read switches modes.
            if std::io::stdin()
                .lock()
                .read_line(&mut line)
                .is_ok_and(|n| n > 0)
            {
                enter.store(true, Ordering::Relaxed);
            }
        });
    }
    println!(
        "building the map; press Enter (or wait {} s) to start querying",
        args.ref_seconds
    );
    let started = Instant::now();
    let mut querying = false;
    let mut ref_times: Vec<u64> = Vec::new();
    let mut last_print = Instant::now();
    let mut last_events = 0;
    let mut biases = None;
    let mut latest = None;
    while started.elapsed().as_secs_f64() < args.seconds && !pipeline.is_stopped() {
        std::thread::sleep(Duration::from_millis(50));
        if !querying
            && (enter.load(Ordering::Relaxed)
                || started.elapsed().as_secs_f64() >= args.ref_seconds)
        {
            querying = pipeline.set_matcher_mode(MatcherMode::Query);
            println!(
                "switching to query mode with {} references",
                ref_times.len()
            );
        }
        while let Some(m) = pipeline.try_recv_match() {
            if m.stored_as.is_some() {
                ref_times.push(m.frame_start_us);
            } else if let Some(best) = m.matches().first() {
                latest = Some((m.frame_start_us, *best));
            }
        }
        while let Some(u) = pipeline.try_recv_control() {
            biases = Some(u.biases);
        }
        if last_print.elapsed() >= Duration::from_secs(1) {
            let s = pipeline.stats();
            let rate = (s.events - last_events) as f64 / last_print.elapsed().as_secs_f64();
            last_events = s.events;
            last_print = Instant::now();
            let mut line = format!(
                "t={:5.1}s cam={:6.2}s decoded {:.2} M ev/s, window rate {:.2e} ev/s, refs {}, drops ctl/match {}/{}",
                started.elapsed().as_secs_f64(),
                s.device_time_us as f64 / 1e6,
                rate / 1e6,
                s.last_rate_hz,
                ref_times.len(),
                s.controller_dropped_events,
                s.matcher_dropped_events
            );
            if let Some(b) = biases {
                for bias in [BiasAddress::RefrBp, BiasAddress::OnBn, BiasAddress::OffBn] {
                    let a = b.current_amperes(bias, CurrentModel::Jaer).unwrap_or(0.0);
                    line.push_str(&format!(" {}={a:.2e}A", bias.name()));
                }
            }
            if let Some((t, best)) = latest {
                let rt = ref_times.get(best.reference).copied().unwrap_or(0);
                line.push_str(&format!(
                    " | query {:.2}s → ref #{} ({:.2}s) d={:.3}",
                    t as f64 / 1e6,
                    best.reference,
                    rt as f64 / 1e6,
                    best.distance
                ));
            }
            println!("{line}");
        }
    }
    let report = pipeline.shutdown()?;
    let h = &report.histograms;
    println!(
        "window close → device ack: {}",
        h.controller.window_close_to_ack.summary_row()
    );
    println!(
        "frame close → match:        {}",
        h.matcher.frame_close_to_match.summary_row()
    );
    Ok(())
}
