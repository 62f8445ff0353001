//! The kernel-coverage summary CI prints: which SIMD kernels ran their own code on this CPU and
//! which could not run here (and so went untested by every kernel test of this run). Run with
//! `--nocapture` to see the two lines; the assertions check that each summary puts every
//! kernel on the side its `is_native` says.

use fastslow::sim::lanes::{self, PassKernel};
use fastslow::vpr::kernels::{self, Kernel};

/// The part of `summary` before and after "NOT RUN on this CPU:".
fn sides(summary: &str) -> (&str, &str) {
    summary
        .split_once("NOT RUN on this CPU:")
        .unwrap_or_else(|| panic!("no NOT RUN part in {summary:?}"))
}

#[test]
fn vpr_kernel_coverage_is_stated() {
    let summary = kernels::coverage_summary();
    eprintln!("kernel coverage: {summary}");
    let (ran, not_run) = sides(&summary);
    assert!(
        ran.starts_with("VPR kernels: ran scalar, wide-"),
        "{summary}"
    );
    for (k, name) in [(Kernel::Avx2, "avx2"), (Kernel::Avx512, "avx512")] {
        let listed_ran = ran.split([',', ';', ' ']).any(|w| w == name);
        let listed_not = not_run.contains(&format!("{name} (Kernel::{k:?} ran the "));
        assert_eq!(listed_ran, k.is_native(), "{name} in {summary}");
        assert_eq!(listed_not, !k.is_native(), "{name} in {summary}");
    }
    if Kernel::Avx512.is_native() && Kernel::Avx2.is_native() {
        assert!(not_run.trim().starts_with("none") || not_run.contains("avx512-vnni"));
    }
    if !Kernel::Avx512.is_native() && Kernel::Avx2.is_native() {
        assert!(
            not_run.contains("avx512 (Kernel::Avx512 ran the avx2 code instead)"),
            "{summary}"
        );
    }
}

#[test]
fn simulator_kernel_coverage_is_stated() {
    let summary = lanes::coverage_summary();
    eprintln!("kernel coverage: {summary}");
    let (ran, not_run) = sides(&summary);
    assert!(
        ran.starts_with("simulator pass kernels: ran portable"),
        "{summary}"
    );
    for (k, name) in [(PassKernel::Avx2, "avx2"), (PassKernel::Avx512, "avx512")] {
        let listed_ran = ran.split([',', ';', ' ']).any(|w| w == name);
        let listed_not = not_run.trim_start().starts_with(&format!("{name} ("))
            || not_run.contains(&format!(", {name} ("));
        assert_eq!(listed_ran, k.is_native(), "{name} in {summary}");
        assert_eq!(listed_not, !k.is_native(), "{name} in {summary}");
    }
    if !PassKernel::Avx512.is_native() {
        assert!(
            not_run.contains("sim::lanes64, is untested here"),
            "{summary}"
        );
    }
}
