//! `fastslow run --quick`: the whole closed loop (simulator → emulated camera → pipeline →
//! map → query → Recall@1) runs and reports what it measured.

use std::process::Command;

#[test]
fn quick_run_reports_recall_bias_trace_and_latency() {
    let out = Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(["run", "--quick"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let recall_line = stdout
        .lines()
        .find(|l| l.starts_with("Recall@1 = "))
        .unwrap_or_else(|| panic!("no Recall@1 line:\n{stdout}"));
    let recall: f64 = recall_line["Recall@1 = ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((0.0..=1.0).contains(&recall), "{recall_line}");
    // Queries were actually matched against references built in the first traversal.
    let queries: usize = recall_line
        .split(" of ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(queries >= 5, "{stdout}");
    assert!(stdout.contains("bias trace"), "{stdout}");
    assert!(
        stdout.contains("| window_close_to_device_ack |"),
        "{stdout}"
    );
}
