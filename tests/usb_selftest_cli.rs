//! `fastslow selftest --emulated`: every step passes on the emulated DAVIS346 fed by the
//! bias-aware simulator, and each injected fault fails its own step with a non-zero exit and a
//! one-line error.

use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_fastslow");

fn selftest(extra: &[&str]) -> Output {
    Command::new(BIN)
        .args(["selftest", "--emulated", "--seconds", "1"])
        .args(extra)
        .output()
        .expect("run fastslow")
}

/// The verdict word of each step line, by step name.
fn verdicts(stdout: &str) -> Vec<(String, String)> {
    stdout
        .lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            match (w.next(), w.next()) {
                (Some(v @ ("PASS" | "FAIL" | "SKIP")), Some(step)) => {
                    Some((step.to_owned(), v.to_owned()))
                }
                _ => None,
            }
        })
        .collect()
}

fn expect(out: &Output, failing: &[&str], skipped: &[&str]) {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let steps = ["open", "versions", "biases", "stream", "refrbp", "losses"];
    let got = verdicts(&stdout);
    let want: Vec<(String, String)> = steps
        .iter()
        .map(|s| {
            let v = if failing.contains(s) {
                "FAIL"
            } else if skipped.contains(s) {
                "SKIP"
            } else {
                "PASS"
            };
            (s.to_string(), v.to_string())
        })
        .collect();
    assert_eq!(got, want, "{stdout}\n{stderr}");
    if failing.is_empty() {
        assert!(out.status.success(), "{stdout}\n{stderr}");
        assert!(stdout.contains("selftest: all 6 steps passed"), "{stdout}");
    } else {
        assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
        let line = stderr.trim_end();
        assert_eq!(line.lines().count(), 1, "one line: {stderr}");
        assert!(line.starts_with("fastslow: error: selftest: "), "{stderr}");
        for f in failing {
            assert!(line.contains(f), "{stderr}");
        }
    }
}

#[test]
fn every_step_passes_on_the_emulated_camera() {
    let out = selftest(&[]);
    expect(&out, &[], &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The RefrBp change lowered the rate; nothing was lost.
    assert!(
        stdout.contains("fell as a longer refractory period makes it"),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "host ring 0 transfers (0 bytes), decoder 0 events (0 resyncs), camera 0 events"
        ),
        "{stdout}"
    );
}

#[test]
fn a_camera_deaf_to_biases_fails_the_refrbp_step() {
    expect(&selftest(&["--fault", "deaf-biases"]), &["refrbp"], &[]);
}

#[test]
fn old_firmware_fails_the_version_step_and_stops() {
    expect(
        &selftest(&["--fault", "old-firmware"]),
        &["versions"],
        &["biases", "stream", "refrbp", "losses"],
    );
}

#[test]
fn lost_transfers_fail_the_loss_step() {
    expect(&selftest(&["--fault", "lose-transfers"]), &["losses"], &[]);
}

#[test]
fn bad_arguments_are_refused_in_one_line() {
    for (args, needle) in [
        (
            &["selftest", "--emulated", "--seconds", "0"][..],
            "--seconds",
        ),
        (
            &["selftest", "--fault", "deaf-biases"][..],
            "--fault needs --emulated",
        ),
    ] {
        let out = Command::new(BIN).args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(needle), "{stderr}");
    }
}
