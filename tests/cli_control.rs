//! `fastslow control`: the CSV per 300 ms window, the Fig. 2 plot, and one-line errors.

use std::process::Command;

fn fastslow(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(args)
        .output()
        .expect("fastslow runs")
}

#[test]
fn one_csv_line_per_window_and_a_png_plot() {
    let png = std::env::temp_dir().join(format!("fastslow-control-{}.png", std::process::id()));
    let o = fastslow(&[
        "control",
        "--controller",
        "fast-slow",
        "--brightness",
        "high",
        "--seconds",
        "1.0",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "t_s,rate_hz,RefrBp,PrBp,PrSFBp,OnBn,OffBn,DiffBn");
    let rows: Vec<&str> = lines[1..]
        .iter()
        .copied()
        .filter(|l| !l.starts_with('#'))
        .collect();
    assert_eq!(rows.len(), 3, "{out}");
    for (i, row) in rows.iter().enumerate() {
        let cols: Vec<f64> = row.split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cols.len(), 8, "{row}");
        assert!((cols[0] - 0.3 * (i + 1) as f64).abs() < 1e-9, "{row}");
        assert!(
            cols[1] > 1e4,
            "a moving camera in high light gives events: {row}"
        );
    }
    assert!(
        out.contains("# summary controller=fast-slow windows=3"),
        "{out}"
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let _ = std::fs::remove_file(&png);
}

#[test]
fn a_run_of_whole_windows_reports_the_last_one() {
    // 1.2 s is four 300 ms windows: the one ending at the run's end is reported too (1.0 s
    // above leaves the fourth window open, so three).
    let o = fastslow(&["control", "--brightness", "high", "--seconds", "1.2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let times: Vec<&str> = out
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split(',').next())
        .collect();
    assert_eq!(times, ["0.300", "0.600", "0.900", "1.200"], "{out}");
    assert!(out.contains("windows=4"), "{out}");
}

#[test]
fn an_unknown_controller_is_one_line() {
    let o = fastslow(&["control", "--controller", "nope", "--seconds", "1"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("unknown controller 'nope'"), "{err}");
}
