//! Latency benchmark of the real-time pipeline: the emulated DAVIS346 replays a simulator
//! recording in a loop (time-compressed to the requested rate, 12 M events/s by default, at the
//! emulator's real-time pacing), the fast-and-slow controller closes its 300 ms windows, and the
//! matcher queries a database of random descriptors (3,000 by default) — on two cores, quiet or
//! with a busy-loop hog on each core. Writes `.hgrm` files and `summary.md` to `--out`.
//!
//! ```text
//! cargo run --release --example latency_bench -- --load quiet --out latency-reports/quiet
//! cargo run --release --example latency_bench -- --load hog --out latency-reports/hog
//! ```

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use fastslow::control::{BiasWrites, Controller, ControllerKind, WindowReport};
use fastslow::davis346::bias::{BiasAddress, BiasSet};
use fastslow::davis346::emulated::EmulatorConfig;
use fastslow::events::Event;
use fastslow::runtime::report::{RunContext, loadavg, summary_markdown, write_report};
use fastslow::runtime::{MatcherSettings, Pipeline, Placements, ReplaySource};
use fastslow::sim::{Brightness, SimConfig, Simulator};
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::database::Database;

#[derive(Debug, Parser)]
struct Args {
    /// quiet, or hog (a busy-loop thread pinned to each core at normal priority).
    #[arg(long, default_value = "quiet")]
    load: String,
    /// Seconds to run the pipeline.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Event rate replayed, events/s.
    #[arg(long, default_value_t = 12e6)]
    rate_hz: f64,
    /// Reference descriptors in the database.
    #[arg(long, default_value_t = 3000)]
    references: usize,
    /// Simulated seconds recorded for the replay loop.
    #[arg(long, default_value_t = 2.0)]
    sim_seconds: f64,
    /// Report directory.
    #[arg(long, default_value = "latency-reports/quiet")]
    out: PathBuf,
    /// Match against a u8-quantised copy of the references.
    #[arg(long)]
    quantized: bool,
    /// Run every thread unpinned at normal priority instead of the default placement.
    #[arg(long)]
    unpinned: bool,
}

/// The fast-and-slow controller, plus a probe write every window it leaves silent: the replay
/// cannot react to biases, so once the controller has saturated it would stop writing and the
/// window → device path would go unmeasured. The probe re-sends the RefrBp word the device
/// already holds (a no-op on the device, a full control transfer on the wire).
struct ProbeEveryWindow(Box<dyn Controller + Send>);

impl Controller for ProbeEveryWindow {
    fn name(&self) -> &str {
        "fast-slow+probe"
    }
    fn window_us(&self) -> u64 {
        self.0.window_us()
    }
    fn band_hz(&self) -> Option<(f64, f64)> {
        self.0.band_hz()
    }
    fn start(&mut self, device: &BiasSet) -> BiasWrites {
        self.0.start(device)
    }
    fn on_window(&mut self, report: &WindowReport, device: &BiasSet) -> BiasWrites {
        let mut w = self.0.on_window(report, device);
        if w.is_empty() {
            w.push(BiasAddress::RefrBp, device.word(BiasAddress::RefrBp));
        }
        w
    }
}

fn record_simulator(seconds: f64) -> anyhow::Result<Vec<Event>> {
    let config = SimConfig {
        brightness: Brightness::High,
        speed_mps: 2.0,
        route_length_m: 20.0,
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(config).context("building the simulator")?;
    let mut events = Vec::new();
    sim.run_until((seconds * 1e6) as u64, &mut events);
    Ok(events)
}

fn random_database(n: usize) -> anyhow::Result<Database> {
    let mut db = Database::new(SEED_DESCRIPTOR_LEN);
    db.reserve(n);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut row = vec![0f32; SEED_DESCRIPTOR_LEN];
    for _ in 0..n {
        for v in &mut row {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            *v = (state >> 40) as f32 / (1u64 << 24) as f32 * 4.0 - 2.0;
        }
        db.push(&row)?;
    }
    Ok(db)
}

fn spawn_hogs(stop: &Arc<AtomicBool>) -> Vec<std::thread::JoinHandle<()>> {
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    cores
        .into_iter()
        .take(2)
        .map(|core| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                core_affinity::set_for_current(core);
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect()
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let hog = match args.load.as_str() {
        "quiet" => false,
        "hog" => true,
        other => anyhow::bail!("--load must be quiet or hog, got {other}"),
    };
    let t0 = Instant::now();
    let recorded = record_simulator(args.sim_seconds)?;
    let natural = recorded.len() as f64 / args.sim_seconds;
    let (events, loop_us) = ReplaySource::compressed_to_rate(&recorded, args.rate_hz);
    eprintln!(
        "recorded {} simulator events ({:.2} M events/s natural) in {:.1} s; loop {:.3} s at {:.1} M events/s",
        recorded.len(),
        natural / 1e6,
        t0.elapsed().as_secs_f64(),
        loop_us as f64 / 1e6,
        args.rate_hz / 1e6
    );
    drop(recorded);
    let db = random_database(args.references)?;
    let replay = ReplaySource::new(Arc::new(events), loop_us, true);

    let stop_hogs = Arc::new(AtomicBool::new(false));
    let loadavg_before = loadavg();
    let hogs = if hog {
        spawn_hogs(&stop_hogs)
    } else {
        Vec::new()
    };
    let placements = if args.unpinned {
        Placements::unpinned()
    } else {
        Placements::default()
    };
    let mut pipeline = Pipeline::builder()
        .emulated(EmulatorConfig::default(), Box::new(replay))
        .controller_boxed(Box::new(ProbeEveryWindow(
            ControllerKind::FastSlow.build(None)?,
        )))
        .reference_database(db)
        .matcher(MatcherSettings {
            quantized: args.quantized,
            ..MatcherSettings::default()
        })
        .placements(placements)
        .start()?;
    let run = Duration::from_secs_f64(args.seconds);
    let started = Instant::now();
    let mut device_dropped = 0;
    while started.elapsed() < run && !pipeline.is_stopped() {
        std::thread::sleep(Duration::from_millis(200));
        while pipeline.try_recv_match().is_some() {}
        while pipeline.try_recv_control().is_some() {}
        if let Some(h) = pipeline.emulator() {
            device_dropped = h.dvs_dropped();
        }
    }
    let report = pipeline.shutdown()?;
    let ctrl = report.controller.name().to_owned();
    stop_hogs.store(true, Ordering::Relaxed);
    for h in hogs {
        let _ = h.join();
    }
    let ctx = RunContext {
        title: format!("Latency benchmark — {}", args.load),
        load: if hog {
            "hog: one busy-loop thread pinned to each of the 2 cores, normal priority".into()
        } else {
            "quiet: no added load".into()
        },
        source: format!(
            "emulated DAVIS346 (real-time pacing, 250 µs control latency) replaying {:.1} s of \
             simulator events (20 m corridor, 2 m/s, high brightness) time-compressed to {:.1} M \
             events/s, looped every {:.3} s",
            args.sim_seconds,
            args.rate_hz / 1e6,
            loop_us as f64 / 1e6
        ),
        database: format!(
            "{} random descriptors (xorshift, uniform in [-2, 2)), 5,590 values each, {} \
             matching; controller {ctrl} (a write every window; see the example's docs)",
            args.references,
            if args.quantized {
                "u8-quantised"
            } else {
                "f32"
            }
        ),
        loadavg_before,
        loadavg_after: loadavg(),
        device_dropped_events: Some(device_dropped),
        command: std::env::args().collect::<Vec<_>>().join(" "),
    };
    write_report(&args.out, &report, &ctx)
        .with_context(|| format!("writing {}", args.out.display()))?;
    print!("{}", summary_markdown(&report, &ctx));
    Ok(())
}
