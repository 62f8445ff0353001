//! `fastslow eval --dataset`: the paper's evaluation on small traversals generated in the
//! QCR-Fast-and-Slow layout (`<exp>/<iter>/aedats/*.aedat`, `<exp>/<iter>/bags/*.bag`).
//!
//! The synthetic camera looks at a textured wall while the robot drives along it: the events of
//! a window depend on the robot's position only (plus brightness-dependent thinning and noise),
//! so a query matches the reference at the same place, and a query of a different wall does
//! not.

mod common;

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::rosbag::pose_bag;
use fastslow::eval::dataset::{DatasetConfig, DatasetError, run_dataset};
use fastslow::eval::report;
use fastslow::eval::{Condition, Method};
use fastslow::events::{Event, Polarity};
use fastslow::formats::aedat::Aedat2Writer;

/// Wall texture resolution: pixels per metre of robot travel.
const PX_PER_M: f64 = 40.0;
/// Sub-steps per 66 ms window at which the visible texture fires.
const STEP_US: u64 = 11_000;
/// First raw timestamp of every file (the stream does not start at 0).
const FIRST_RAW_US: u64 = 5_000;

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One synthetic traversal.
struct Traverse {
    /// Which wall (texture seed).
    wall: u64,
    /// Noise seed.
    noise: u64,
    /// Camera time recorded, µs.
    duration_us: u64,
    /// Robot speed, m/s.
    speed_mps: f64,
    /// Share of texture events kept (brightness).
    keep: f64,
    /// Random noise events per sub-step.
    noise_events: u32,
    /// Recording start, ms since the epoch.
    creation_ms: u64,
}

impl Traverse {
    fn new(wall: u64, noise: u64, speed_mps: f64, condition: Condition, creation_ms: u64) -> Self {
        let (keep, noise_events) = match condition {
            Condition::High => (1.0, 0),
            Condition::Medium => (0.8, 100),
            Condition::Low => (0.6, 300),
        };
        Self {
            wall,
            noise,
            duration_us: 5_000_000,
            speed_mps,
            keep,
            noise_events,
            creation_ms,
        }
    }

    /// Position at raw time `t_us`, metres.
    fn position_m(&self, t_us: u64) -> f64 {
        self.speed_mps * t_us as f64 * 1e-6
    }

    /// Writes the AEDAT 2.0 file: at every sub-step each visible 4 × 4 texture block that is
    /// active for a polarity fires one event at a pseudo-random pixel of the block.
    fn write_aedat(&self, path: &Path) {
        let file = BufWriter::new(File::create(path).unwrap());
        let mut w = Aedat2Writer::new(file, self.creation_ms).unwrap();
        let mut t = FIRST_RAW_US;
        let mut step = 0u64;
        while t < FIRST_RAW_US + self.duration_us {
            let shift_px = (self.position_m(t) * PX_PER_M) as u64;
            let mut events = Vec::new();
            for by in 0..65u64 {
                for bx in 0..87u64 {
                    let world_bx = bx + shift_px / 4;
                    for (p, polarity) in [(0u64, Polarity::Off), (1, Polarity::On)] {
                        let texture = mix(self.wall ^ (world_bx << 20) ^ (by << 8) ^ p);
                        if texture % 100 >= 10 {
                            continue;
                        }
                        let r = mix(self.noise ^ (step << 32) ^ (world_bx << 12) ^ (by << 2) ^ p);
                        if (r % 1000) as f64 >= self.keep * 1000.0 {
                            continue;
                        }
                        let x = bx * 4 + (r >> 10) % 4;
                        let y = by * 4 + (r >> 12) % 4;
                        if x < 346 && y < 260 {
                            events.push(Event::new(t, x as u16, y as u16, polarity));
                        }
                    }
                }
            }
            for i in 0..self.noise_events {
                let r = mix(self.noise ^ 0xABCD ^ (step << 20) ^ u64::from(i));
                let polarity = if r & 1 == 1 {
                    Polarity::On
                } else {
                    Polarity::Off
                };
                events.push(Event::new(
                    t,
                    ((r >> 8) % 346) as u16,
                    ((r >> 20) % 260) as u16,
                    polarity,
                ));
            }
            for (i, e) in events.iter().enumerate() {
                // Spread the sub-step's events over its 11 ms, in time order.
                let dt = i as u64 * STEP_US / events.len().max(1) as u64;
                w.write_event(&Event {
                    t_us: e.t_us + dt,
                    ..*e
                })
                .unwrap();
            }
            t += STEP_US;
            step += 1;
        }
        w.finish().unwrap();
    }

    /// Writes the bag: a pose every 50 ms from 1 s before to 1 s after the recording.
    fn write_bag(&self, path: &Path) {
        let start_s = self.creation_ms as f64 / 1000.0;
        let poses: Vec<(f64, f64, f64)> = (0..(self.duration_us / 50_000 + 40))
            .map(|k| {
                let raw_us = (k * 50_000) as i64 - 1_000_000;
                let x = self.speed_mps * raw_us.max(0) as f64 * 1e-6;
                (start_s + raw_us as f64 * 1e-6, x, 0.25)
            })
            .collect();
        std::fs::write(path, pose_bag(&poses)).unwrap();
    }
}

/// A directory for one test under Cargo's temporary folder for integration tests, removed
/// with everything in it when the returned guard drops (also when the test fails).
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("eval-dataset-{name}-"))
        .tempdir_in(env!("CARGO_TARGET_TMPDIR"))
        .unwrap()
}

/// Writes one iteration of `exp` (files `<short>_<c>_<ref|qry>`): references h and l, queries
/// h, m, l; `foreign_low_query` makes the low query look at a different wall.
fn write_iteration(root: &Path, exp: &str, short: &str, iteration: u32, foreign_low_query: bool) {
    let dir = root.join(exp).join(iteration.to_string());
    std::fs::create_dir_all(dir.join("aedats")).unwrap();
    std::fs::create_dir_all(dir.join("bags")).unwrap();
    let roles = [
        ("h_ref", Condition::High, 3.0),
        ("l_ref", Condition::Low, 3.0),
        ("h_qry", Condition::High, 2.5),
        ("m_qry", Condition::Medium, 2.5),
        ("l_qry", Condition::Low, 2.5),
    ];
    for (i, (stem, condition, speed)) in roles.into_iter().enumerate() {
        let wall = if foreign_low_query && stem == "l_qry" {
            99
        } else {
            7
        };
        let creation_ms = 1_700_000_000_000 + 60_000 * i as u64;
        let t = Traverse::new(wall, 1000 + i as u64, speed, condition, creation_ms);
        t.write_aedat(&dir.join("aedats").join(format!("{short}_{stem}.aedat")));
        t.write_bag(&dir.join("bags").join(format!("{short}_{stem}.bag")));
    }
}

/// The shared dataset: Fast_Slow and PxBw, one iteration each (PxBw's low query is of another
/// wall); PxTh exists without iterations.
fn dataset() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        // Shared by the tests of this file, so it outlives each of them: a fixed folder under
        // Cargo's temporary folder, rebuilt by every run (one copy, not in the system temporary
        // folder).
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval-dataset-layout");
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        write_iteration(&root, "Fast_Slow", "c", 1, false);
        write_iteration(&root, "PxBw", "ln", 1, true);
        std::fs::create_dir_all(root.join("PxTh")).unwrap();
        root
    })
}

fn config() -> DatasetConfig {
    let mut c = DatasetConfig::default();
    c.rules.drop_leading = 5;
    // The synthetic route is 12–15 m long: a 1 m tolerance keeps chance matches rare.
    c.tolerance_m = 1.0;
    c.sequence_length = 3;
    c
}

#[test]
fn recall_follows_appearance_and_the_report_has_the_tables() {
    let out = run_dataset(dataset(), &config(), &|_| {}).unwrap();
    let r = &out.results;
    let ours = Method::preset("Ours", fastslow::control::ControllerKind::FastSlow);
    let pxbw = Method::preset("PxBw", fastslow::control::ControllerKind::PxBw);
    // 2 experiments × 2 references × 3 queries.
    assert_eq!(r.scores.len(), 12, "{:?}", r.scores.keys());
    assert_eq!(r.traversals.len(), 10);
    for reference in [Condition::High, Condition::Low] {
        for q in Condition::ALL {
            let s = r.score(&ours, 0, reference, q).unwrap();
            assert!(
                s.recall_1() >= 0.95,
                "ours {reference:?}→{q:?}: {}",
                s.recall_1()
            );
            assert!(s.n_query > 50 && s.n_ref > 50, "{} {}", s.n_ref, s.n_query);
        }
        // Same wall: matched; a different wall: near chance (a 2 m window of a 15 m route).
        let same = r.score(&pxbw, 0, reference, Condition::High).unwrap();
        assert!(same.recall_1() >= 0.95, "{}", same.recall_1());
        let foreign = r.score(&pxbw, 0, reference, Condition::Low).unwrap();
        assert!(foreign.recall_1() < 0.4, "{}", foreign.recall_1());
    }
    // Reading statistics: every event of every file decoded, stationary frames none (the robot
    // never stops), the last frame always dropped.
    for (key, stats) in &out.traversals {
        assert!(stats.aedat.dvs_events > 100_000, "{key:?}");
        assert_eq!(stats.frames_outside_ground_truth, 0, "{key:?}");
        assert!(
            (4.9..5.1).contains(&stats.camera_s),
            "{key:?} {}",
            stats.camera_s
        );
        let info = &r.traversals[key];
        assert_eq!(info.filters.stationary, 1, "{key:?} {:?}", info.filters);
        assert_eq!(info.filters.leading, 5);
    }
    // Absent experiments and iterations are listed, not fatal.
    let skipped = out.skipped.join("\n");
    assert!(
        skipped.contains("default_params: no directory"),
        "{skipped}"
    );
    assert!(
        skipped.contains("PxTh: no iteration directories"),
        "{skipped}"
    );
    assert!(
        skipped.contains("Fast_Slow iteration 2: no directory"),
        "{skipped}"
    );
    assert!(skipped.contains("n10: no directory"), "{skipped}");

    let dir_guard = temp_dir("report");
    let dir = dir_guard.path();
    let files = report::write_report(r, dir, "fastslow eval --dataset test").unwrap();
    let md = std::fs::read_to_string(dir.join("results.md")).unwrap();
    assert!(
        md.starts_with("# fastslow evaluation on recordings"),
        "{md}"
    );
    assert!(md.contains("### Table I: Recall@1, high brightness reference set"));
    assert!(md.contains("### Table II: Recall@1, low brightness reference set"));
    assert!(md.contains("| Fast_Slow | 1 | fast-slow |"), "{md}");
    assert!(md.contains("- PxTh: no iteration directories"), "{md}");
    // No bias trace in recordings: no trace figure, loop columns unknown.
    assert!(!md.contains("trace-fast-slow.png"));
    assert!(md.contains("| Ours | ref-high |"), "{md}");
    assert!(md.contains("| – | – | – |"), "{md}");
    // The low-query column of PxBw in Table I is its foreign-wall recall, run 1.
    let table1 = md.split("### Table II").next().unwrap();
    let run1 = table1.lines().find(|l| l.starts_with("| 1 |")).unwrap();
    let cells: Vec<&str> = run1.split('|').map(str::trim).collect();
    // Columns: low × (Default, PxBw, RfPr, PxTh, the three baselines under the paper's band,
    // which the dataset does not have, Ours), medium × 8, high × 8.
    let at = |q: usize, m: usize| cells[2 + q * 8 + m];
    assert_eq!(at(0, 0), "–");
    let foreign = r
        .score(&pxbw, 0, Condition::High, Condition::Low)
        .unwrap()
        .recall_1();
    assert_eq!(at(0, 1), format!("{foreign:.2}"));
    let ours_high = r
        .score(&ours, 0, Condition::High, Condition::High)
        .unwrap()
        .recall_1();
    assert_eq!(at(2, 7), format!("{ours_high:.2}"));
    assert_eq!(at(0, 6), "–");
    eprintln!("{table1}");
    assert!(dir.join("pr-ref-high-query-low.png").is_file());
    let csv = std::fs::read_to_string(dir.join("scores.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 12);
    assert!(files.iter().all(|f| f.is_file()));
}

#[test]
fn a_missing_bag_is_named() {
    let root_guard = temp_dir("missing-bag");
    let root = root_guard.path();
    let dir = root.join("RfPr").join("1");
    std::fs::create_dir_all(dir.join("aedats")).unwrap();
    std::fs::create_dir_all(dir.join("bags")).unwrap();
    for stem in ["h_ref", "l_ref", "h_qry", "m_qry", "l_qry"] {
        std::fs::write(dir.join("aedats").join(format!("lr_{stem}.aedat")), b"").unwrap();
        if stem != "m_qry" {
            std::fs::write(dir.join("bags").join(format!("lr_{stem}.bag")), b"").unwrap();
        }
    }
    let e = run_dataset(root, &config(), &|_| {}).unwrap_err();
    let missing = dir.join("bags").join("lr_m_qry.bag");
    assert_eq!(
        e.to_string(),
        format!(
            "{}: missing file (RfPr iteration 1, qry-medium)",
            missing.display()
        )
    );
    // A root without any experiment is an error, not an empty report.
    let empty_guard = temp_dir("empty");
    let empty = empty_guard.path();
    let e = run_dataset(empty, &config(), &|_| {}).unwrap_err();
    assert!(matches!(e, DatasetError::Layout { .. }));
    assert!(e.to_string().contains("no experiment found"), "{e}");
    // An unknown experiment filter is named.
    let mut c = config();
    c.experiments = vec!["Fast-Slow".into()];
    let e = run_dataset(root, &c, &|_| {}).unwrap_err();
    assert!(
        e.to_string()
            .contains("unknown dataset experiment 'Fast-Slow'"),
        "{e}"
    );
}

#[test]
fn a_malformed_aedat_file_of_a_traversal_is_named() {
    let root_guard = temp_dir("malformed");
    let root = root_guard.path();
    let dir = root.join("n2").join("1");
    std::fs::create_dir_all(dir.join("aedats")).unwrap();
    std::fs::create_dir_all(dir.join("bags")).unwrap();
    for stem in ["h_ref", "h_qry", "m_qry", "l_qry"] {
        let t = Traverse {
            duration_us: 300_000,
            ..Traverse::new(7, 1, 3.0, Condition::High, 1_700_000_000_000)
        };
        t.write_aedat(&dir.join("aedats").join(format!("ab_{stem}.aedat")));
        t.write_bag(&dir.join("bags").join(format!("ab_{stem}.bag")));
    }
    let bad = dir.join("aedats").join("ab_m_qry.aedat");
    std::fs::write(
        &bad,
        b"#!AER-DAT2.0\r\n# no creation time\r\n\0\0\0\0\0\0\0\x01",
    )
    .unwrap();
    let mut c = config();
    c.workers = 1;
    c.rules.drop_leading = 0;
    let e = run_dataset(root, &c, &|_| {}).unwrap_err();
    assert!(matches!(e, DatasetError::NoCreationTime { .. }), "{e}");
    assert!(e.to_string().starts_with(&bad.display().to_string()), "{e}");
}

#[test]
fn the_cli_runs_on_the_dataset() {
    let out_dir_guard = temp_dir("cli");
    let out_dir = out_dir_guard.path();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(["eval", "--dataset"])
        .arg(dataset())
        .args(["--dataset-experiments", "Fast_Slow", "--drop-leading", "5"])
        .args(["--tolerance-m", "1", "--out"])
        .arg(out_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("### Table I"), "{stdout}");
    assert!(
        stdout.contains("skipped (absent): Fast_Slow iteration 5"),
        "{stdout}"
    );
    assert!(stdout.contains("5 traversals"), "{stdout}");
    assert!(out_dir.join("results.md").is_file());
    // A simulator-only flag with --dataset is refused.
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(["eval", "--quick", "--dataset"])
        .arg(dataset())
        .output()
        .unwrap();
    assert!(!output.status.success());
}

#[test]
fn frames_and_ground_truth_follow_the_reference_windowing() {
    use fastslow::eval::dataset::{TraversalOptions, read_traversal};
    use fastslow::formats::aedat::Aedat2Reader;
    use fastslow::vpr::frames::{CountMode, reference_frames};
    let dir_guard = temp_dir("windowing");
    let dir = dir_guard.path();
    let t = Traverse {
        duration_us: 1_000_000,
        ..Traverse::new(7, 3, 3.0, Condition::High, 1_700_000_123_456)
    };
    let (aedat, bag) = (dir.join("x.aedat"), dir.join("x.bag"));
    t.write_aedat(&aedat);
    t.write_bag(&bag);
    let c = config();
    let options = TraversalOptions {
        rules: c.rules,
        aedat: c.aedat,
        tf_frames: c.tf_frames,
    };
    let (run, stats) = read_traversal(&aedat, &bag, &options).unwrap();
    // The reference's offline windowing of the same events (the whole file in memory here).
    let events: Vec<Event> = Aedat2Reader::open(&aedat)
        .unwrap()
        .events()
        .map(Result::unwrap)
        .collect();
    let (frames, _) = reference_frames(&events, 66_000, CountMode::Wrap);
    let kept: Vec<u64> = frames
        .iter()
        .filter(|f| c.rules.occupancy.keeps(f))
        .map(|f| f.start_us)
        .collect();
    assert_eq!(run.frame_start_us, kept);
    assert_eq!(run.frames_total, frames.len() as u64);
    assert_eq!(stats.aedat.dvs_events, events.len() as u64);
    // Ground truth: the pose nearest to the window start on the shared epoch clock. Window k
    // starts at raw time FIRST_RAW_US + 66 ms·k; poses are every 50 ms of raw time.
    for (start, pos) in run.frame_start_us.iter().zip(&run.positions_m) {
        let raw_us = FIRST_RAW_US + start;
        let pose_us = (raw_us + 24_999) / 50_000 * 50_000;
        let x = t.position_m(pose_us);
        assert!((pos[0] - x).abs() <= 5e-4, "{start}: {pos:?} vs {x}");
        assert_eq!(pos[1], 0.25);
    }
}
