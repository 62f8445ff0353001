//! `fastslow run`: the closed loop end to end on the embedded default — the simulator behind the
//! emulated DAVIS346, the real-time pipeline on two cores. A reference traversal in high
//! brightness builds the map; a query traversal of the same corridor in low brightness is matched
//! against it, both under the chosen controller (fast-and-slow by default). Prints Recall@1
//! (5 m tolerance, ground truth from the simulator's trajectory), a bias-trace summary and the
//! latency percentiles.
//!
//! The simulator integrates every pixel and runs slower than real time, so the emulated camera
//! runs with as-fast-as-possible pacing here (lossless; rate windows close on camera time).

use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args as ClapArgs;
use fastslow::control::ControllerKind;
use fastslow::davis346::bias::{BiasAddress, BiasSet, CurrentModel};
use fastslow::davis346::emulated::{EmulatorConfig, Pacing};
use fastslow::runtime::{
    ControlUpdate, LatencyHistogram, MatchResult, MatcherMode, MatcherSettings, Pipeline,
    PipelineReport,
};
use fastslow::sim::traversal::{SpeedProfile, Trajectory};
use fastslow::sim::{Brightness, SimConfig, Simulator};
use fastslow::vpr::database::Database;
use fastslow::vpr::metrics::GroundTruth;
use fastslow::vpr::{DEFAULT_TOLERANCE_M, frames::DEFAULT_WINDOW_US};

/// Arguments of `fastslow run`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Route length, metres.
    #[arg(long, default_value_t = 45.0)]
    route_m: f64,
    /// Speed, m/s (constant, so that the route takes route / speed seconds of camera time).
    #[arg(long, default_value_t = 5.0)]
    speed_mps: f64,
    /// A short run (3 m route) for tests and smoke checks.
    #[arg(long)]
    quick: bool,
    /// Controller preset used for both traversals.
    #[arg(long, default_value = "fast-slow")]
    controller: String,
    /// World seed (the corridor); the traversals use noise seeds 1 and 2.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulator integration step, µs (2 ms keeps the default run near a minute).
    #[arg(long, default_value_t = 2000)]
    step_us: u32,
}

/// One traversal's outcome.
struct Traversal {
    report: PipelineReport,
    results: Vec<MatchResult>,
    updates: Vec<ControlUpdate>,
    trajectory: Trajectory,
    lateral_m: f64,
    wall_s: f64,
}

/// Runs `fastslow run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let route_m = if args.quick { 3.0 } else { args.route_m };
    if !(route_m.is_finite() && route_m > 0.0 && route_m <= 1000.0) {
        anyhow::bail!("--route-m must be in (0, 1000], got {route_m}");
    }
    if !(args.speed_mps.is_finite() && args.speed_mps > 0.0 && args.speed_mps <= 20.0) {
        anyhow::bail!("--speed-mps must be in (0, 20], got {}", args.speed_mps);
    }
    let kind: ControllerKind = args.controller.parse()?;
    let started = Instant::now();
    let base = SimConfig {
        world_seed: args.seed,
        route_length_m: route_m,
        speed_mps: args.speed_mps,
        speed_profile: SpeedProfile::Constant,
        biases: BiasSet::jaer_defaults(),
        step_us: args.step_us,
        ..SimConfig::default()
    };
    let world = Simulator::build_world(&base).context("building the corridor")?;
    println!(
        "fastslow run: {route_m} m corridor at {} m/s, controller {}, simulator behind the \
         emulated DAVIS346 (as-fast-as-possible pacing)",
        args.speed_mps,
        kind.name()
    );
    let reference = traverse(
        SimConfig {
            noise_seed: 1,
            brightness: Brightness::High,
            ..base.clone()
        },
        &world,
        kind,
        None,
    )?;
    let db = reference.report.matcher.database.clone();
    let ref_times = reference.report.matcher.reference_times_us.clone();
    print_traversal("reference (high brightness)", &reference, kind);
    let query = traverse(
        SimConfig {
            noise_seed: 2,
            brightness: Brightness::Low,
            ..base
        },
        &world,
        kind,
        Some(db),
    )?;
    print_traversal("query (low brightness)", &query, kind);
    let (recall, hits, queries) = recall_at_1(&reference, &ref_times, &query);
    println!(
        "Recall@1 = {recall:.3} ({hits} of {queries} queries within {DEFAULT_TOLERANCE_M} m, \
         {} references)",
        ref_times.len()
    );
    println!("total {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

fn traverse(
    config: SimConfig,
    world: &std::sync::Arc<fastslow::sim::world::World>,
    kind: ControllerKind,
    db: Option<Database>,
) -> anyhow::Result<Traversal> {
    let sim = Simulator::with_world(config, world.clone()).context("building the simulator")?;
    let end_us = sim.route_end_us();
    let trajectory = sim.trajectory().clone();
    let lateral_m = sim.position_m(0).1;
    let building = db.is_none();
    let settings = MatcherSettings {
        mode: if building {
            MatcherMode::Build
        } else {
            MatcherMode::Query
        },
        top_k: 1,
        max_references: (end_us / DEFAULT_WINDOW_US) as usize + 16,
        ..MatcherSettings::default()
    };
    let emulator = EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..EmulatorConfig::default()
    };
    let mut builder = Pipeline::builder()
        .emulated(emulator, Box::new(sim))
        .controller(kind)
        .matcher(settings);
    if let Some(db) = db {
        builder = builder.reference_database(db);
    }
    let wall = Instant::now();
    let mut pipeline = builder.start()?;
    let mut results = Vec::new();
    let mut updates = Vec::new();
    while pipeline.stats().device_time_us < end_us && !pipeline.is_stopped() {
        std::thread::sleep(Duration::from_millis(20));
        while let Some(m) = pipeline.try_recv_match() {
            results.push(m);
        }
        while let Some(u) = pipeline.try_recv_control() {
            updates.push(u);
        }
    }
    let report = pipeline.shutdown()?;
    Ok(Traversal {
        report,
        results,
        updates,
        trajectory,
        lateral_m,
        wall_s: wall.elapsed().as_secs_f64(),
    })
}

fn position(t: &Traversal, frame_start_us: u64) -> [f64; 2] {
    let mid = frame_start_us + DEFAULT_WINDOW_US / 2;
    [t.trajectory.position_m(mid), t.lateral_m]
}

/// Recall@1: the share of queries whose closest reference lies within the tolerance
/// ([`GroundTruth::is_match`]).
fn recall_at_1(
    reference: &Traversal,
    ref_times: &[Option<u64>],
    query: &Traversal,
) -> (f64, usize, usize) {
    let refs: Vec<[f64; 2]> = ref_times
        .iter()
        .map(|t| position(reference, t.unwrap_or(0)))
        .collect();
    let queried: Vec<&MatchResult> = query.results.iter().filter(|m| m.len > 0).collect();
    let qpos: Vec<[f64; 2]> = queried
        .iter()
        .map(|m| position(query, m.frame_start_us))
        .collect();
    let gt = GroundTruth {
        references_m: &refs,
        queries_m: &qpos,
        tolerance_m: DEFAULT_TOLERANCE_M,
    };
    let hits = queried
        .iter()
        .enumerate()
        .filter(|(q, m)| gt.is_match(m.top[0].reference, *q))
        .count();
    let n = queried.len();
    (if n == 0 { 0.0 } else { hits as f64 / n as f64 }, hits, n)
}

fn amps(b: &BiasSet, bias: BiasAddress) -> f64 {
    b.current_amperes(bias, CurrentModel::Jaer).unwrap_or(0.0)
}

fn print_traversal(name: &str, t: &Traversal, kind: ControllerKind) {
    let s = &t.report.stats;
    println!(
        "{name}: {:.1} s camera time in {:.1} s wall, {} events, {} frames ({} kept), {} windows",
        s.device_time_us as f64 / 1e6,
        t.wall_s,
        s.events,
        s.frames,
        s.frames - s.frames_rejected,
        s.windows
    );
    let band = t.report.controller.band_hz();
    let rates: Vec<f64> = t.updates.iter().map(|u| u.window.rate_hz).collect();
    let in_band = band.map_or(0, |(lo, hi)| {
        rates.iter().filter(|&&r| r >= lo && r <= hi).count()
    });
    let (lo, hi) = rates
        .iter()
        .fold((f64::INFINITY, 0f64), |(a, b), &r| (a.min(r), b.max(r)));
    println!(
        "  bias trace ({}): {} bias writes acknowledged; window rate {:.3e}..{:.3e} ev/s, \
         {in_band} of {} windows in band {}",
        kind.name(),
        s.bias_writes_acked,
        if rates.is_empty() { 0.0 } else { lo },
        hi,
        rates.len(),
        band.map_or("none".into(), |(a, b)| format!("[{a:.1e}, {b:.1e}]"))
    );
    if let (Some(first), Some(last)) = (t.updates.first(), t.updates.last()) {
        for bias in [
            BiasAddress::RefrBp,
            BiasAddress::PrBp,
            BiasAddress::OnBn,
            BiasAddress::OffBn,
        ] {
            println!(
                "    {:<7} {:.3e} A → {:.3e} A",
                bias.name(),
                amps(&first.biases, bias),
                amps(&last.biases, bias)
            );
        }
    }
    println!(
        "  drops: controller {} events, matcher {} events, undercounted windows {}",
        s.controller_dropped_events, s.matcher_dropped_events, s.undercounted_windows
    );
    let h = &t.report.histograms;
    println!(
        "  latency (µs): {}",
        LatencyHistogram::summary_header()
            .lines()
            .next()
            .unwrap_or("")
    );
    for hist in [
        &h.ingest.window_close_to_ack,
        &h.controller.window_close_to_enqueue,
        &h.matcher.frame_close_to_match,
        &h.matcher.decode_to_match,
    ] {
        println!("  {}", hist.summary_row());
    }
}
