//! `fastslow run --quick`: the whole closed loop (simulator → emulated camera → pipeline →
//! map → query → Recall@1) runs for Default and fast-and-slow and reports what it measured, as
//! a table and as CSV.

use std::process::Command;

/// One CSV row of the summary.
#[derive(Debug)]
struct Row {
    method: String,
    reference: String,
    query: String,
    recall: f64,
    chance: f64,
    bias_writes: u64,
    windows_in_band: u64,
}

fn run_quick(extra: &[&str]) -> (String, Vec<Row>) {
    run_with(&["--quick"], extra)
}

fn run_with(base: &[&str], extra: &[&str]) -> (String, Vec<Row>) {
    // One folder per call: the tests of this file run in parallel.
    let dir = std::env::temp_dir().join(format!(
        "fastslow-run-{}-{}",
        std::process::id(),
        base.len() * 16 + extra.len()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("summary.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .arg("run")
        .args(base)
        .args(["--summary-csv", csv.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("method,reference,query,recall_at_1,chance,bias_writes,windows_in_band")
    );
    let rows = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 7, "{l}");
            Row {
                method: f[0].into(),
                reference: f[1].into(),
                query: f[2].into(),
                recall: f[3].parse().unwrap(),
                chance: f[4].parse().unwrap(),
                bias_writes: f[5].parse().unwrap(),
                windows_in_band: f[6].parse().unwrap(),
            }
        })
        .collect();
    (stdout, rows)
}

#[test]
fn quick_run_compares_default_and_fast_slow_on_both_cross_brightness_pairs() {
    let (stdout, rows) = run_quick(&[]);
    let pairs: Vec<(&str, &str, &str)> = rows
        .iter()
        .map(|r| (r.method.as_str(), r.reference.as_str(), r.query.as_str()))
        .collect();
    assert_eq!(
        pairs,
        [
            ("default", "high", "low"),
            ("default", "low", "high"),
            ("fast-slow", "high", "low"),
            ("fast-slow", "low", "high"),
        ]
    );
    for r in &rows {
        assert!((0.0..=1.0).contains(&r.recall), "{r:?}");
        // On the quick 6 m route almost every reference lies within 5 m of a query.
        assert!(r.chance > 0.5 && r.chance <= 1.0, "{r:?}");
    }
    // Default writes only its start-up biases; fast-and-slow controls.
    assert!(rows[0].bias_writes < rows[2].bias_writes, "{rows:?}");
    assert!(rows[2].windows_in_band > 0, "{rows:?}");
    // The table and the per-traversal lines are printed, with the latency paths.
    assert!(stdout.contains("| method | reference | query | Recall@1 | chance |"));
    for method in ["default", "fast-slow"] {
        for what in ["high brightness, map", "low brightness, query"] {
            assert!(stdout.contains(&format!("{method}, {what}:")), "{stdout}");
        }
    }
    assert!(
        stdout.contains("| window_close_to_device_ack |"),
        "{stdout}"
    );
    assert!(stdout.contains("| frame_close_to_match |"), "{stdout}");
    // Queries were actually matched: the live pair's row counts them.
    let live = stdout
        .lines()
        .find(|l| l.starts_with("| default | high | low |"))
        .unwrap();
    let matched: usize = live
        .split(" of ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(matched >= 20, "{live}");
}

#[test]
fn quick_run_without_shot_noise_says_so() {
    let (stdout, rows) = run_quick(&["--no-shot-noise", "--controllers", "fast-slow"]);
    assert!(stdout.contains("shot noise off"), "{stdout}");
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|r| r.method == "fast-slow"));
}

/// Place recognition works end to end: in the same light, on a 20 m route where a random
/// reference choice scores about 0.5, the live pipeline's Recall@1 is far above that, in both
/// directions. A pipeline that matched nothing, or matched at random, fails here.
#[test]
fn same_light_run_recognises_places_far_above_chance() {
    let (_, rows) = run_with(
        &[
            "--route-m",
            "20",
            "--speed-mps",
            "2",
            "--drop-leading",
            "30",
            "--controllers",
            "default",
            "--low-brightness",
            "1",
        ],
        &[],
    );
    assert_eq!(rows.len(), 2);
    for r in &rows {
        assert!(r.chance > 0.3 && r.chance < 0.7, "{r:?}");
        assert!(r.recall >= r.chance + 0.25, "{r:?}");
    }
}
