//! `fastslow run`: the closed loop end to end on the embedded default — the simulator behind the
//! emulated DAVIS346, the real-time pipeline on two cores — for jAER's default biases and for
//! the fast-and-slow controller, over the same corridor and the same traversal draws.
//!
//! Each method drives two traversals: one in high brightness (noise seed 1) and one in low
//! brightness (noise seed 2). The high one is driven with the matcher building the map; the low
//! one is matched against that map live, frame by frame, and its descriptors are recorded, so it
//! is also the map of the reverse pair (low reference, high query), whose queries are the high
//! traversal's descriptors matched with the same matcher. As in the reference pipeline, the
//! first 200 places of every traversal are neither matched against nor scored: they hold the
//! controller's start-up transient (the fast-and-slow controller starts from the paper's initial
//! biases and takes several seconds of windows to bring RefrBp to its working point). One table follows: method, reference,
//! query, Recall@1 (5 m tolerance, ground truth from the simulator's trajectory), the chance level
//! (the Recall@1 a uniformly random reference choice scores on the same ground truth), bias writes
//! and windows in the controller's band; then the bias traces and latency percentiles.
//!
//! The simulator integrates every pixel and runs slower than real time on small machines, so
//! the emulated camera runs with as-fast-as-possible pacing here (lossless; rate windows close on
//! camera time).
//!
//! Section numbers (§) are those of the VPR reference, `docs/reference/vpr-pipeline.md`.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args as ClapArgs;
use fastslow::control::ControllerKind;
use fastslow::control::{PAPER_RATE_HIGH_HZ, PAPER_RATE_LOW_HZ};
use fastslow::davis346::bias::{BiasAddress, BiasSet, CurrentModel};
use fastslow::davis346::emulated::{EmulatorConfig, Pacing};
use fastslow::runtime::{
    ControlUpdate, LatencyHistogram, MatchResult, MatcherMode, MatcherSettings, Pipeline,
    PipelineReport,
};
use fastslow::sim::traversal::{SpeedProfile, Trajectory};
use fastslow::sim::{Brightness, SimConfig, Simulator};
use fastslow::vpr::database::Database;
use fastslow::vpr::matcher::{Match, Matcher};
use fastslow::vpr::metrics::{GroundTruth, chance_recall_at_1};
use fastslow::vpr::{
    DEFAULT_TOLERANCE_M, REFERENCE_DROPPED_LEADING_DESCRIPTORS, frames::DEFAULT_WINDOW_US,
};

/// The paper's event-rate band [R−, R+], events/s: the yardstick of the table's "windows in
/// band" column for every method.
const PAPER_BAND_HZ: (f64, f64) = (PAPER_RATE_LOW_HZ, PAPER_RATE_HIGH_HZ);

/// Arguments of `fastslow run`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Route length, metres (60 m at 1 m/s: 910 places per traversal, 710 after the leading
    /// 200 are dropped, on which a random reference choice scores about 0.20 with the 5 m
    /// tolerance).
    #[arg(long, default_value_t = 60.0)]
    route_m: f64,
    /// Speed, m/s (constant, so that each traversal takes route / speed seconds of camera time;
    /// 1 m/s is the evaluation's nominal speed).
    #[arg(long, default_value_t = 1.0)]
    speed_mps: f64,
    /// A short run (6 m route, 10 leading places dropped) for tests and smoke checks.
    #[arg(long)]
    quick: bool,
    /// Leading places dropped from every traversal before matching and scoring, as the
    /// reference pipeline does (§3 step 6.6: the controller's start-up transient is not a
    /// place). Default 200, the reference's; 10 with `--quick`.
    #[arg(long)]
    drop_leading: Option<usize>,
    /// Methods to compare, comma separated controller presets (`fastslow control --help` lists
    /// them).
    #[arg(long, value_delimiter = ',', default_value = "default,fast-slow")]
    controllers: Vec<String>,
    /// World seed (the corridor); the traversals use noise seeds 1 (high) and 2 (low).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulator integration step, µs.
    #[arg(long, default_value_t = 2000)]
    step_us: u32,
    /// Turn the simulator's photoreceptor shot noise off (leak and hot pixels stay): a gain
    /// that survives this comes from signal events.
    #[arg(long)]
    no_shot_noise: bool,
    /// Light level of the low traversal: low (the paper's closed aperture), medium, or a light
    /// gain relative to high brightness.
    #[arg(long, default_value = "low")]
    low_brightness: Brightness,
    /// Also write the table as CSV to this file (header
    /// `method,reference,query,recall_at_1,chance,bias_writes,windows_in_band`).
    #[arg(long)]
    summary_csv: Option<PathBuf>,
}

/// One traversal's outcome.
struct Traversal {
    report: PipelineReport,
    results: Vec<MatchResult>,
    updates: Vec<ControlUpdate>,
    trajectory: Trajectory,
    lateral_m: f64,
    route_end_us: u64,
    wall_s: f64,
}

impl Traversal {
    /// Ground-truth position of the frame starting at `frame_start_us`: along the route at the
    /// frame's middle, across at the traversal's lateral offset, metres.
    fn position(&self, frame_start_us: u64) -> [f64; 2] {
        let mid = frame_start_us + DEFAULT_WINDOW_US / 2;
        [self.trajectory.position_m(mid), self.lateral_m]
    }

    /// Windows whose rate lay in the paper's band [R−, R+] (whatever band the method itself
    /// controls to, so that methods compare), and windows in all.
    fn windows_in_band(&self) -> (usize, usize) {
        let (lo, hi) = PAPER_BAND_HZ;
        let n = self.updates.len();
        let inside = self
            .updates
            .iter()
            .filter(|u| u.window.rate_hz >= lo && u.window.rate_hz <= hi)
            .count();
        (inside, n)
    }
}

/// One row of the table.
struct Row {
    method: String,
    reference: &'static str,
    query: &'static str,
    recall: Recall,
    bias_writes: u64,
    windows_in_band: (usize, usize),
}

/// Recall@1 and its chance level on one pair.
#[derive(Debug, Clone, Copy)]
struct Recall {
    at_1: f64,
    chance: f64,
    hits: usize,
    queries: usize,
    references: usize,
}

/// Runs `fastslow run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let route_m = if args.quick { 6.0 } else { args.route_m };
    let drop = args.drop_leading.unwrap_or(if args.quick {
        10
    } else {
        REFERENCE_DROPPED_LEADING_DESCRIPTORS
    });
    if !(route_m.is_finite() && route_m > 0.0 && route_m <= 1000.0) {
        anyhow::bail!("--route-m must be in (0, 1000], got {route_m}");
    }
    if !(args.speed_mps.is_finite() && args.speed_mps > 0.0 && args.speed_mps <= 20.0) {
        anyhow::bail!("--speed-mps must be in (0, 20], got {}", args.speed_mps);
    }
    let places = (route_m / args.speed_mps * 1e6 / DEFAULT_WINDOW_US as f64) as usize;
    if drop >= places {
        anyhow::bail!(
            "--drop-leading {drop} leaves no places: a {route_m} m traversal at {} m/s has \
             {places} frames of {} ms",
            args.speed_mps,
            DEFAULT_WINDOW_US / 1000
        );
    }
    let kinds = args
        .controllers
        .iter()
        .map(|c| c.parse::<ControllerKind>())
        .collect::<Result<Vec<_>, _>>()?;
    if kinds.is_empty() {
        anyhow::bail!("--controllers names no controller");
    }
    let started = Instant::now();
    let base = SimConfig {
        world_seed: args.seed,
        route_length_m: route_m,
        speed_mps: args.speed_mps,
        speed_profile: SpeedProfile::Constant,
        biases: BiasSet::jaer_defaults(),
        step_us: args.step_us,
        shot_noise: !args.no_shot_noise,
        ..SimConfig::default()
    };
    let world = Simulator::build_world(&base).context("building the corridor")?;
    println!(
        "fastslow run: {route_m} m corridor at {} m/s, methods {}, simulator behind the emulated \
         DAVIS346 (as-fast-as-possible pacing){}",
        args.speed_mps,
        kinds
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", "),
        if args.no_shot_noise {
            ", shot noise off"
        } else {
            ""
        }
    );
    let mut rows = Vec::new();
    for &kind in &kinds {
        let high = traverse(
            SimConfig {
                noise_seed: 1,
                brightness: Brightness::High,
                ..base.clone()
            },
            &world,
            kind,
            None,
        )?;
        print_traversal(&kind.name(), "high brightness, map", &high);
        let map = high.map(drop)?;
        let low = traverse(
            SimConfig {
                noise_seed: 2,
                brightness: args.low_brightness,
                ..base.clone()
            },
            &world,
            kind,
            Some(map),
        )?;
        print_traversal(&kind.name(), "low brightness, query", &low);
        let writes = high.report.stats.bias_writes_acked + low.report.stats.bias_writes_acked;
        let in_band = |a: (usize, usize), b: (usize, usize)| (a.0 + b.0, a.1 + b.1);
        let both = in_band(high.windows_in_band(), low.windows_in_band());
        rows.push(Row {
            method: kind.name(),
            reference: "high",
            query: "low",
            recall: live_recall(&high, &low, drop),
            bias_writes: writes,
            windows_in_band: both,
        });
        rows.push(Row {
            method: kind.name(),
            reference: "low",
            query: "high",
            recall: reverse_recall(&high, &low, drop)?,
            bias_writes: writes,
            windows_in_band: both,
        });
    }
    print_table(&rows);
    if let Some(path) = &args.summary_csv {
        write_csv(path, &rows).with_context(|| format!("writing {}", path.display()))?;
    }
    println!("total {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

fn traverse(
    config: SimConfig,
    world: &std::sync::Arc<fastslow::sim::world::World>,
    kind: ControllerKind,
    map: Option<Database>,
) -> anyhow::Result<Traversal> {
    let sim = Simulator::with_world(config, world.clone()).context("building the simulator")?;
    let end_us = sim.route_end_us();
    let trajectory = sim.trajectory().clone();
    let lateral_m = sim.position_m(0).1;
    let building = map.is_none();
    let settings = MatcherSettings {
        mode: if building {
            MatcherMode::Build
        } else {
            MatcherMode::Query
        },
        top_k: 1,
        max_references: (end_us / DEFAULT_WINDOW_US) as usize + 16,
        record_queries: !building,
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
    if let Some(map) = map {
        builder = builder.reference_database(map);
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
        route_end_us: end_us,
        wall_s: wall.elapsed().as_secs_f64(),
    })
}

/// Recall@1 and its chance level ([`chance_recall_at_1`]), given each query's top-1 reference.
fn recall(refs: &[[f64; 2]], queries: &[[f64; 2]], top1: &[usize]) -> Recall {
    let gt = GroundTruth {
        references_m: refs,
        queries_m: queries,
        tolerance_m: DEFAULT_TOLERANCE_M,
    };
    let hits = top1
        .iter()
        .enumerate()
        .filter(|&(q, &r)| gt.is_match(r, q))
        .count();
    let n = queries.len();
    Recall {
        at_1: if n == 0 { 0.0 } else { hits as f64 / n as f64 },
        // No queries or no references: nothing to be right about by chance either.
        chance: chance_recall_at_1(&gt).unwrap_or(0.0),
        hits,
        queries: n,
        references: refs.len(),
    }
}

/// Indices of the places among frames starting at `starts_us`: the first `drop` are the
/// controller's start-up transient, and a frame that does not end by `route_end_us` was
/// (partly) taken with the camera standing still at the route's end, so it shows noise, not a
/// place (a noise-only reference attracts every sparse query).
fn place_indices(starts_us: &[u64], drop: usize, route_end_us: u64) -> Vec<usize> {
    starts_us
        .iter()
        .enumerate()
        .filter(|&(_, &t)| t + DEFAULT_WINDOW_US <= route_end_us)
        .map(|(i, _)| i)
        .skip(drop)
        .collect()
}

/// The rows `rows` of `db`, in order, as a database of their own.
fn select_rows(db: &Database, rows: &[usize]) -> anyhow::Result<Database> {
    let mut out = Database::new(db.dim());
    out.reserve(rows.len());
    for &i in rows {
        let row = db.row(i).context("map row")?;
        out.push(&row[..db.dim()])?;
    }
    Ok(out)
}

impl Traversal {
    /// Frame start of each reference this traversal built, µs.
    fn map_starts_us(&self) -> Vec<u64> {
        let times = &self.report.matcher.reference_times_us;
        times.iter().map(|t| t.unwrap_or(0)).collect()
    }

    /// The places of the map this traversal built (see [`place_indices`]).
    fn map_places(&self, drop: usize) -> Vec<usize> {
        place_indices(&self.map_starts_us(), drop, self.route_end_us)
    }

    /// This traversal's map, restricted to its places: what a query traversal is matched
    /// against.
    fn map(&self, drop: usize) -> anyhow::Result<Database> {
        select_rows(&self.report.matcher.database, &self.map_places(drop))
    }
}

/// The live pair: the low traversal's frames matched by the pipeline against the high
/// traversal's places; only the low traversal's places are scored.
fn live_recall(map: &Traversal, query: &Traversal, drop: usize) -> Recall {
    let starts = map.map_starts_us();
    let refs: Vec<[f64; 2]> = map
        .map_places(drop)
        .into_iter()
        .map(|i| map.position(starts[i]))
        .collect();
    let matched: Vec<&MatchResult> = query.results.iter().filter(|m| m.len > 0).collect();
    let match_starts: Vec<u64> = matched.iter().map(|m| m.frame_start_us).collect();
    let places = place_indices(&match_starts, drop, query.route_end_us);
    let qpos: Vec<[f64; 2]> = places
        .iter()
        .map(|&i| query.position(match_starts[i]))
        .collect();
    let top1: Vec<usize> = places
        .iter()
        .map(|&i| matched[i].top[0].reference)
        .collect();
    recall(&refs, &qpos, &top1)
}

/// The reverse pair: the high traversal's places matched against the low traversal's recorded
/// ones, with the matcher the pipeline uses.
fn reverse_recall(high: &Traversal, low: &Traversal, drop: usize) -> anyhow::Result<Recall> {
    let out = &low.report.matcher;
    let ref_places = place_indices(&out.query_times_us, drop, low.route_end_us);
    let refs: Vec<[f64; 2]> = ref_places
        .iter()
        .map(|&i| low.position(out.query_times_us[i]))
        .collect();
    let map = select_rows(&out.queries, &ref_places)?;
    let queries = &high.report.matcher.database;
    let starts = high.map_starts_us();
    let query_places = high.map_places(drop);
    let qpos: Vec<[f64; 2]> = query_places
        .iter()
        .map(|&i| high.position(starts[i]))
        .collect();
    let mut matcher = Matcher::new();
    let mut top: Vec<Match> = Vec::with_capacity(1);
    let mut top1 = Vec::with_capacity(query_places.len());
    for &q in &query_places {
        let row = queries.row(q).context("query row")?;
        matcher
            .top_k(&map, &row[..queries.dim()], 1, &mut top)
            .context("matching the reverse pair")?;
        top1.push(top.first().map_or(usize::MAX, |m| m.reference));
    }
    Ok(recall(&refs, &qpos, &top1))
}

fn print_table(rows: &[Row]) {
    println!(
        "| method | reference | query | Recall@1 | chance | bias writes | windows in [R−, R+] |"
    );
    println!("|---|---|---|---|---|---|---|");
    for r in rows {
        println!(
            "| {} | {} | {} | {:.3} ({} of {}, {} refs) | {:.3} | {} | {} of {} |",
            r.method,
            r.reference,
            r.query,
            r.recall.at_1,
            r.recall.hits,
            r.recall.queries,
            r.recall.references,
            r.recall.chance,
            r.bias_writes,
            r.windows_in_band.0,
            r.windows_in_band.1
        );
    }
}

fn write_csv(path: &std::path::Path, rows: &[Row]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        f,
        "method,reference,query,recall_at_1,chance,bias_writes,windows_in_band"
    )?;
    for r in rows {
        writeln!(
            f,
            "{},{},{},{:.6},{:.6},{},{}",
            r.method,
            r.reference,
            r.query,
            r.recall.at_1,
            r.recall.chance,
            r.bias_writes,
            r.windows_in_band.0
        )?;
    }
    f.flush()
}

fn amps(b: &BiasSet, bias: BiasAddress) -> f64 {
    b.current_amperes(bias, CurrentModel::Jaer).unwrap_or(0.0)
}

fn print_traversal(method: &str, what: &str, t: &Traversal) {
    let s = &t.report.stats;
    println!(
        "{method}, {what}: {:.1} s camera time in {:.1} s wall, {} events, {} frames ({} kept), \
         {} windows",
        s.device_time_us as f64 / 1e6,
        t.wall_s,
        s.events,
        s.frames,
        s.frames - s.frames_rejected,
        s.windows
    );
    let (inside, n) = t.windows_in_band();
    let (lo, hi) = t.updates.iter().fold((f64::INFINITY, 0f64), |(a, b), u| {
        (a.min(u.window.rate_hz), b.max(u.window.rate_hz))
    });
    println!(
        "  bias trace: {} bias writes acknowledged; window rate {:.3e}..{:.3e} ev/s, {inside} of \
         {n} windows in the paper's band [{:.1e}, {:.1e}]",
        s.bias_writes_acked,
        if n == 0 { 0.0 } else { lo },
        hi,
        PAPER_BAND_HZ.0,
        PAPER_BAND_HZ.1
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
        &h.controller.window_close_to_ack,
        &h.controller.window_close_to_decision,
        &h.matcher.frame_close_to_match,
        &h.matcher.decode_to_match,
    ] {
        println!("  {}", hist.summary_row());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_skip_the_leading_frames_and_those_past_the_route_end() {
        let w = DEFAULT_WINDOW_US;
        let starts: Vec<u64> = (0..10).map(|i| i * w).collect();
        // The route ends inside frame 7: frames 7..9 are not places; the first 2 are dropped.
        assert_eq!(place_indices(&starts, 2, 7 * w + w / 2), [2, 3, 4, 5, 6]);
        // A frame ending exactly at the route's end is a place.
        assert_eq!(place_indices(&starts, 0, 3 * w), [0, 1, 2]);
        // Dropping more than there is leaves nothing.
        assert!(place_indices(&starts, 20, u64::MAX / 2).is_empty());
    }

    #[test]
    fn selected_rows_keep_their_order_and_values() {
        let mut db = Database::new(3);
        for i in 0..4 {
            let v = i as f32;
            db.push(&[v, v + 0.5, -v]).unwrap();
        }
        let sub = select_rows(&db, &[1, 3]).unwrap();
        assert_eq!(sub.len(), 2);
        assert_eq!(&sub.row(0).unwrap()[..3], &[1.0, 1.5, -1.0]);
        assert_eq!(&sub.row(1).unwrap()[..3], &[3.0, 3.5, -3.0]);
        assert!(select_rows(&db, &[4]).is_err());
    }
}
