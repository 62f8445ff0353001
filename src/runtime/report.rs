//! The latency report of a run: one `.hgrm` per path and a Markdown summary with the machine,
//! the placement in force, the load, the rate achieved, every drop, and a verdict against the
//! 300 ms control window.

use std::fmt::Write as _;
use std::io;
use std::path::Path;

use super::latency::LatencyHistogram;
use super::pipeline::PipelineReport;

/// The hard limit: a bias update must land inside the 300 ms window, µs.
pub const WINDOW_LIMIT_US: u64 = 300_000;
/// Goal for window close → device ack at the 99.9th percentile, µs.
pub const GOAL_P999_US: u64 = 2_000;
/// Goal for the window close → device ack maximum, µs.
pub const GOAL_MAX_US: u64 = 10_000;
/// Goal for frame close → match result, µs.
pub const GOAL_MATCH_US: u64 = 10_000;

/// What the report says about the run besides the pipeline's own report.
#[derive(Debug, Clone, Default)]
pub struct RunContext {
    /// Title line, e.g. `latency benchmark, quiet`.
    pub title: String,
    /// `quiet` or `hog` (and what the hog was).
    pub load: String,
    /// Source description (emulated camera fed by …, rate asked for).
    pub source: String,
    /// Reference database description.
    pub database: String,
    /// 1-, 5-, 15-minute load averages before the run.
    pub loadavg_before: String,
    /// The same after the run.
    pub loadavg_after: String,
    /// Events the emulated device dropped (host too slow), if known.
    pub device_dropped_events: Option<u64>,
    /// The command that produced the report.
    pub command: String,
}

/// The CPU model (first `model name` of `/proc/cpuinfo`) and the number of cores visible.
pub fn machine() -> (String, usize) {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (model, cores)
}

/// `/proc/loadavg`'s first three fields, or `unknown`.
pub fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into())
}

/// Every histogram of the report, in report order.
pub fn histograms(r: &PipelineReport) -> Vec<&LatencyHistogram> {
    let h = &r.histograms;
    vec![
        &h.controller.window_close_to_ack,
        &h.controller.window_close_to_decision,
        &h.controller.control_transfer,
        &h.controller.queue_wait,
        &h.ingest.transfer_gap,
        &h.ingest.host_ring_depth,
        &h.matcher.decode_to_frame_close,
        &h.matcher.frame_close_to_match,
        &h.matcher.decode_to_match,
        &h.ingest.controller_queue_depth,
        &h.ingest.matcher_queue_depth,
    ]
}

/// The verdict lines: hard limit and goals, each met or missed with the measured value.
pub fn verdict(r: &PipelineReport) -> Vec<String> {
    let ack = &r.histograms.controller.window_close_to_ack;
    let m = &r.histograms.matcher.frame_close_to_match;
    let mark = |ok: bool| if ok { "MET" } else { "MISSED" };
    let mut v = Vec::new();
    if ack.count() == 0 {
        v.push("window close → device ack: NO SAMPLES (no bias write was issued)".into());
    } else {
        v.push(format!(
            "hard limit, window close → device ack max < 300 ms: {} (max {} µs)",
            mark(ack.max_us() < WINDOW_LIMIT_US),
            ack.max_us()
        ));
        v.push(format!(
            "goal, p99.9 < 2 ms: {} (p99.9 {} µs)",
            mark(ack.quantile_us(0.999) < GOAL_P999_US),
            ack.quantile_us(0.999)
        ));
        v.push(format!(
            "goal, max < 10 ms: {} (max {} µs)",
            mark(ack.max_us() < GOAL_MAX_US),
            ack.max_us()
        ));
    }
    if m.count() == 0 {
        v.push("frame close → match: NO SAMPLES".into());
    } else {
        v.push(format!(
            "goal, match result within 10 ms of frame close: {} (max {} µs, p99.9 {} µs)",
            mark(m.max_us() < GOAL_MATCH_US),
            m.max_us(),
            m.quantile_us(0.999)
        ));
    }
    v
}

/// The Markdown summary.
pub fn summary_markdown(r: &PipelineReport, ctx: &RunContext) -> String {
    let (model, cores) = machine();
    let s = &r.stats;
    let secs = r.elapsed.as_secs_f64().max(1e-9);
    let mut t = String::new();
    let _ = writeln!(t, "# {}\n", ctx.title);
    let _ = writeln!(t, "- command: `{}`", ctx.command);
    let _ = writeln!(t, "- machine: {model}, {cores} cores visible");
    let _ = writeln!(
        t,
        "- load: {}; load average (1/5/15 min) before {}, after {} (\"quiet\" adds no load; the \
         load average counts every other process on the machine too)",
        ctx.load, ctx.loadavg_before, ctx.loadavg_after
    );
    for (name, p) in ["ingest", "controller", "matcher", "USB event"]
        .iter()
        .zip(r.placements.iter().chain(&r.usb_event_thread))
    {
        let _ = write!(t, "- {name} thread: {p}");
        if !p.warnings.is_empty() {
            let _ = write!(t, " (warnings: {})", p.warnings.join("; "));
        }
        let _ = writeln!(t);
    }
    let _ = writeln!(t, "- source: {}", ctx.source);
    let _ = writeln!(t, "- reference database: {}", ctx.database);
    let _ = writeln!(t, "- duration: {secs:.1} s");
    let _ = writeln!(
        t,
        "- events decoded: {} ({:.2} M events/s achieved), transfers {}",
        s.events,
        s.events as f64 / secs / 1e6,
        s.transfers
    );
    let _ = writeln!(
        t,
        "- losses before the stages: camera FIFO {} DVS events read from the camera ({} \
         external-input events; {} statistics reads, {} failed){}; host USB ring {} transfers \
         ({} bytes); decoder {} events ({} resynchronisations, {} uncertain)",
        s.device_dropped_events,
        s.device_extinput_dropped,
        s.device_stats_reads,
        s.device_stats_failures,
        ctx.device_dropped_events.map_or(String::new(), |d| format!(
            ", {d} by the emulator's own count"
        )),
        s.host_dropped_transfers,
        s.host_dropped_bytes,
        s.decoder_dropped_events,
        s.decoder_resyncs,
        s.decoder_uncertain_resyncs,
    );
    let _ = writeln!(
        t,
        "- losses between stages: controller queue {} events; matcher queue {} events; bias \
         commands {}; to the embedder: match results {}, controller updates {}",
        s.controller_dropped_events,
        s.matcher_dropped_events,
        s.bias_commands_dropped,
        s.match_results_dropped,
        s.control_updates_dropped
    );
    let _ = writeln!(
        t,
        "- marked: {} undercounted windows of {}; {} incomplete frames of {} (matched and \
         flagged); anything lost: {}",
        s.undercounted_windows,
        s.windows,
        s.incomplete_frames,
        s.frames,
        if s.lost_any() { "yes" } else { "no" },
    );
    let _ = writeln!(
        t,
        "- bias commands {} ({} writes acknowledged); frames {} ({} rejected by occupancy); \
         matches {}",
        s.bias_commands, s.bias_writes_acked, s.frames, s.frames_rejected, s.matches
    );
    let _ = writeln!(t, "\n## Latency (µs; queue depths in batches)\n");
    let _ = writeln!(t, "{}", LatencyHistogram::summary_header());
    for h in histograms(r) {
        let _ = writeln!(t, "{}", h.summary_row());
    }
    let _ = writeln!(t, "\n## Verdict\n");
    for line in verdict(r) {
        let _ = writeln!(t, "- {line}");
    }
    t
}

/// Writes `<dir>/<path>.hgrm` for every histogram and `<dir>/summary.md`.
pub fn write_report(dir: &Path, r: &PipelineReport, ctx: &RunContext) -> io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for h in histograms(r) {
        let mut f = io::BufWriter::new(std::fs::File::create(
            dir.join(format!("{}.hgrm", h.name())),
        )?);
        h.write_hgrm(&mut f)?;
    }
    std::fs::write(dir.join("summary.md"), summary_markdown(r, ctx))
}
