//! `fastslow eval`: the quick configuration end to end (every experiment, every output file),
//! determinism across worker counts, and one-line errors for bad arguments. Sharding and
//! merging: tests/eval_shard.rs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fastslow(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(args)
        .output()
        .expect("fastslow runs")
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastslow-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn quick_evaluation_writes_every_table_and_figure() {
    let dir = out_dir("quick");
    let o = fastslow(&["eval", "--quick", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = read(&dir.join("results.md"));
    for needle in [
        "### Table I: Recall@1, high brightness reference set",
        "### Table II: Recall@1, low brightness reference set",
        "| Average |",
        "| Std. dev. |",
        "## ablation-n",
        "## ablation-components",
        "## extensions",
        "| N=10 |",
        "| fast+slow |",
        "| robust |",
        "| Chance level |",
        "### Table I normalised: (Recall@1 − chance) / (1 − chance)",
        "## noise-off: gains over Default with and without shot noise",
        "Without shot noise the gain over Default vanishes for:",
        "fastslow eval --quick",
    ] {
        assert!(md.contains(needle), "results.md lacks {needle:?}:\n{md}");
    }
    for png in [
        "pr-ref-high-query-low.png",
        "pr-ref-low-query-high.png",
        "trace-fast-slow.png",
        "ablation-n.png",
        "ablation-components.png",
        "extensions.png",
    ] {
        let bytes = std::fs::read(dir.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
    // One row per scored pair: the tables' 8 methods × 6 pairs, 9 ablation/extension methods ×
    // 3 queries against the high reference ("Ours" is shared, not re-run), and the 8 noise-off
    // methods × 2 references × 2 queries.
    let csv = read(&dir.join("scores.csv"));
    assert!(csv.starts_with("method_key,") && csv.lines().next().unwrap().ends_with(",chance_r1"));
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 8 * 6 + 9 * 3 + 8 * 4, "{csv}");
    for row in &rows {
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols.len(), 17, "{row}");
        let r1: f64 = cols[6].parse().unwrap();
        let r100: f64 = cols[11].parse().unwrap();
        assert!((0.0..=1.0).contains(&r1) && r1 <= r100, "{row}");
        let n_query: usize = cols[5].parse().unwrap();
        assert!(n_query > 10, "{row}");
        let chance: f64 = cols[16].parse().unwrap();
        assert!((0.0..=1.0).contains(&chance), "{row}");
        // The quick run's 1 m tolerance on its 5 m route puts chance near 0.4; a traversal
        // matched against one in the same light must recognise its places far above that.
        assert!(chance < 0.6, "{row}");
        if cols[2] == cols[3] {
            assert!(r1 >= chance + 0.4, "same-light pair at chance: {row}");
        }
    }
    assert_eq!(
        rows.iter().filter(|r| r.contains("+noshot,")).count(),
        8 * 4
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("108 traversals"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn results_do_not_depend_on_the_number_of_workers() {
    let run = |workers: &str| {
        let dir = out_dir(&format!("det{workers}"));
        let o = fastslow(&[
            "eval",
            "--quick",
            "--experiments",
            "ablation-components",
            "--workers",
            workers,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = read(&dir.join("scores.csv"));
        let _ = std::fs::remove_dir_all(&dir);
        csv
    };
    let one = run("1");
    assert_eq!(one.lines().count(), 1 + 4 * 3);
    assert_eq!(one, run("2"));
}

#[test]
fn bad_arguments_give_one_line_errors() {
    let o = fastslow(&["eval", "--quick", "--experiments", "tabels"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("unknown experiment 'tabels'"), "{err}");
    let o = fastslow(&["eval", "--route-m=-3"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("route_m"), "{err}");
}
