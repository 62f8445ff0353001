//! The C API's call overhead per match result: the same kind of pipeline drained through
//! `fs_pipeline_poll_match` (a caller-owned `FsMatchResult`, status code, panic guard) and
//! through the Rust `Pipeline::try_recv_match`, in one run.
//!
//! ```text
//! cargo run --release --example capi_overhead -- [ROUNDS]   # default 20 rounds per API
//! ```
//!
//! Each API gets its own pipeline on the synthetic emulated camera (as fast as possible,
//! unpinned, querying a 5-place map). A round waits until 256 results are queued, then times
//! taking exactly those 256; the table gives the median and the best round in ns per result,
//! and the cost of a poll that finds the queue empty. The C API is called here through its
//! `extern "C"` functions from Rust; a C caller adds the shared library's PLT indirection.

use std::hint::black_box;
use std::ptr::null_mut;
use std::time::{Duration, Instant};

use fastslow::capi::*;
use fastslow::davis346::emulated::{EmulatorConfig, Pacing, SyntheticConfig, SyntheticSource};
use fastslow::runtime::{Pipeline, Placements};
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::database::Database;

const BATCH: u64 = 256;
const EMPTY_POLLS: u32 = 200_000;

fn map() -> Database {
    let mut db = Database::new(SEED_DESCRIPTOR_LEN);
    for r in 0..5 {
        let row: Vec<f32> = (0..SEED_DESCRIPTOR_LEN)
            .map(|i| ((i * (r + 3)) % 7) as f32)
            .collect();
        db.push(&row).expect("row of the right length");
    }
    db
}

/// Waits until `queued(stats)` reaches `target`.
fn wait_until(mut matches_so_far: impl FnMut() -> u64, target: u64) {
    let t0 = Instant::now();
    while matches_so_far() < target {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the pipeline stopped producing results"
        );
        std::thread::sleep(Duration::from_micros(500));
    }
}

fn summary(name: &str, mut per_result_ns: Vec<f64>, empty_ns: f64) {
    per_result_ns.sort_by(f64::total_cmp);
    let median = per_result_ns[per_result_ns.len() / 2];
    println!(
        "| {name} | {} | {median:.0} | {:.0} | {empty_ns:.1} |",
        per_result_ns.len() as u64 * BATCH,
        per_result_ns[0]
    );
}

fn c_api(rounds: u32) -> (Vec<f64>, f64) {
    let dir = std::env::temp_dir().join(format!("fastslow-capi-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("map.fsdb");
    map().save(&path).expect("map saved");
    let c_path = std::ffi::CString::new(path.to_str().expect("UTF-8 temp path")).expect("no NUL");
    let config = fs_config_new();
    let mut db = null_mut();
    let mut p = null_mut();
    // SAFETY: live handles, a NUL-terminated path, local out-pointers.
    unsafe {
        assert_eq!(fs_database_load(c_path.as_ptr(), &mut db), FsStatus::FsOk);
        assert_eq!(fs_config_set_database(config, db), FsStatus::FsOk);
        fs_database_free(db);
        assert_eq!(
            fs_config_source_synthetic(config, 2_000_000, FS_PACING_AS_FAST_AS_POSSIBLE),
            FsStatus::FsOk
        );
        assert_eq!(fs_config_set_unpinned(config, true), FsStatus::FsOk);
        assert_eq!(fs_pipeline_start(config, &mut p), FsStatus::FsOk);
        fs_config_free(config);
    }
    let stats = || {
        let mut s = FsStats::default();
        // SAFETY: `p` is live until fs_pipeline_free below; `s` is a local.
        unsafe { fs_pipeline_stats(p, &mut s) };
        s.matches
    };
    let mut drained = 0;
    let mut per_result = Vec::new();
    let mut m = FsMatchResult::default();
    for _ in 0..rounds {
        wait_until(stats, drained + BATCH);
        let t0 = Instant::now();
        for _ in 0..BATCH {
            // SAFETY: `p` is live; `m` is a local.
            let s = unsafe { fs_pipeline_poll_match(p, &mut m) };
            assert_eq!(s, FsStatus::FsOk);
            black_box(&m);
        }
        per_result.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        drained += BATCH;
    }
    // Empty polls: results keep coming (about one per ms), so only the polls that find the
    // queue empty are counted; the few that take a result are inside the time.
    let mut empty = 0u32;
    let t0 = Instant::now();
    while empty < EMPTY_POLLS {
        // SAFETY: `p` is live; `m` is a local.
        if unsafe { fs_pipeline_poll_match(p, &mut m) } == FsStatus::FsNone {
            empty += 1;
        }
    }
    let empty_ns = t0.elapsed().as_nanos() as f64 / f64::from(EMPTY_POLLS);
    // SAFETY: `p` is live and freed once.
    unsafe {
        assert_eq!(fs_pipeline_stop(p, null_mut()), FsStatus::FsOk);
        fs_pipeline_free(p);
    }
    let _ = std::fs::remove_dir_all(&dir);
    (per_result, empty_ns)
}

fn rust_api(rounds: u32) -> (Vec<f64>, f64) {
    let camera = SyntheticSource::new(SyntheticConfig {
        rate_hz: 2_000_000,
        ..SyntheticConfig::default()
    });
    let emulator = EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..EmulatorConfig::default()
    };
    let mut p = Pipeline::builder()
        .emulated(emulator, Box::new(camera))
        .reference_database(map())
        .placements(Placements::unpinned())
        .start()
        .expect("pipeline started");
    let mut drained = 0;
    let mut per_result = Vec::new();
    for _ in 0..rounds {
        wait_until(|| p.stats().matches, drained + BATCH);
        let t0 = Instant::now();
        for _ in 0..BATCH {
            let m = p.try_recv_match().expect("a queued result");
            black_box(&m);
        }
        per_result.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        drained += BATCH;
    }
    let mut empty = 0u32;
    let t0 = Instant::now();
    while empty < EMPTY_POLLS {
        if black_box(p.try_recv_match()).is_none() {
            empty += 1;
        }
    }
    let empty_ns = t0.elapsed().as_nanos() as f64 / f64::from(EMPTY_POLLS);
    p.shutdown().expect("clean shutdown");
    (per_result, empty_ns)
}

fn main() {
    let rounds: u32 = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("ROUNDS is a positive integer"))
        .unwrap_or(20)
        .max(1);
    println!(
        "| API | results taken | ns per result (median round) | best round | empty poll, ns |"
    );
    println!("|---|---|---|---|---|");
    let (rust, rust_empty) = rust_api(rounds);
    summary("Rust `Pipeline::try_recv_match`", rust, rust_empty);
    let (c, c_empty) = c_api(rounds);
    summary("C `fs_pipeline_poll_match`", c, c_empty);
}
