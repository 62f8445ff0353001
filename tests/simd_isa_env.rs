//! `FASTSLOW_ISA` at the command line: a value naming no instruction set is one error line and
//! exit 1; a request above the CPU is capped with one warning line; and every choice gives the
//! simulator's event stream byte for byte.

use std::path::PathBuf;
use std::process::{Command, Output};

use fastslow::simd::Isa;

const BIN: &str = env!("CARGO_BIN_EXE_fastslow");

fn sim(isa: Option<&str>, out: Option<&PathBuf>) -> Output {
    let mut cmd = Command::new(BIN);
    cmd.args(["sim", "--brightness", "high", "--seconds", "0.3"]);
    if let Some(p) = out {
        cmd.arg("--out").arg(p);
    }
    cmd.env_remove("FASTSLOW_ISA");
    if let Some(v) = isa {
        cmd.env("FASTSLOW_ISA", v);
    }
    cmd.output().expect("fastslow runs")
}

#[test]
fn an_unknown_value_is_one_error_line() {
    let out = sim(Some("neon"), None);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("fastslow: error: FASTSLOW_ISA=\"neon\" names no instruction set"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn a_request_above_the_cpu_is_capped_with_a_warning() {
    let out = sim(Some("avx512"), None);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
    if Isa::Avx512.is_native() {
        assert!(warnings.is_empty(), "{err}");
    } else {
        assert_eq!(
            warnings,
            [format!(
                "fastslow: warning: FASTSLOW_ISA=avx512 asks for more than this CPU has; running {}",
                Isa::cpu_best().name()
            )],
            "{err}"
        );
    }
}

#[test]
fn every_choice_gives_the_same_events() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(format!("{name}.csv"));
    let default = path("default");
    let base = sim(None, Some(&default));
    assert!(base.status.success());
    let expected = std::fs::read(&default).unwrap();
    assert!(expected.len() > 10_000, "too few events to compare");
    for isa in ["scalar", "portable", "avx2", "avx512"] {
        let p = path(isa);
        let out = sim(Some(isa), Some(&p));
        assert!(out.status.success(), "{isa}");
        assert_eq!(out.stdout, base.stdout, "{isa}: window rates differ");
        assert!(
            std::fs::read(&p).unwrap() == expected,
            "{isa}: events differ"
        );
    }
}
