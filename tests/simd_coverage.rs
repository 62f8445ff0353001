//! The kernel-coverage summary CI prints: which instruction sets' kernels (the VPR kernels and
//! the simulator's pixel pass, from the one SIMD layer `fastslow::simd`) ran their own code on
//! this CPU and which could not run here (and so went untested by every kernel test of this
//! run). Run with `--nocapture` to see the line. The assertions work out from the CPU's
//! features (not from the layer's own detection) which instruction sets must be listed on each
//! side.

use fastslow::simd;

/// True when the running CPU has every named x86-64 feature (false elsewhere).
fn cpu_has(features: &[&str]) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        features.iter().all(|f| match *f {
            "avx2" => std::arch::is_x86_feature_detected!("avx2"),
            "fma" => std::arch::is_x86_feature_detected!("fma"),
            "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
            "avx512bw" => std::arch::is_x86_feature_detected!("avx512bw"),
            "avx512dq" => std::arch::is_x86_feature_detected!("avx512dq"),
            "avx512vl" => std::arch::is_x86_feature_detected!("avx512vl"),
            other => panic!("unknown feature {other}"),
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = features;
        false
    }
}

/// The names listed after "ran" and the text after "NOT RUN on this CPU:".
fn sides<'a>(summary: &'a str, prefix: &str) -> (Vec<&'a str>, &'a str) {
    let rest = summary
        .strip_prefix(prefix)
        .unwrap_or_else(|| panic!("{summary:?} does not start with {prefix:?}"));
    let (ran, not_run) = rest
        .split_once("; NOT RUN on this CPU: ")
        .unwrap_or_else(|| panic!("no NOT RUN part in {summary:?}"));
    (ran.split(", ").collect(), not_run)
}

#[test]
fn kernel_coverage_is_stated() {
    let summary = simd::coverage_summary();
    eprintln!("kernel coverage: {summary}");
    let (ran, not_run) = sides(&summary, "SIMD kernels: ran ");
    let avx2 = cpu_has(&["avx2"]);
    let avx512 = avx2 && cpu_has(&["avx512f", "avx512bw", "avx512dq", "avx512vl", "fma"]);
    assert_eq!(ran[0], "scalar", "{summary}");
    assert!(ran[1].starts_with("wide-"), "{summary}");
    let mut rest = vec![];
    if avx2 {
        rest.push("avx2");
    }
    if avx512 {
        rest.push("avx512");
    }
    // With AVX-512, "avx512-vnni" is listed on one side or the other.
    let listed: Vec<&str> = ran[2..]
        .iter()
        .copied()
        .filter(|&n| n != "avx512-vnni")
        .collect();
    assert_eq!(listed, rest, "{summary}");
    let untested_512 = "avx512 (untested here: the VPR AVX-512 kernels and the simulator's \
                        AVX-512 event path; Isa::Avx512 ran the";
    match (avx2, avx512) {
        (_, true) => assert!(
            not_run == "none" || not_run.starts_with("avx512-vnni ("),
            "{summary}"
        ),
        (true, false) => assert_eq!(
            not_run,
            format!("{untested_512} avx2 code instead)"),
            "{summary}"
        ),
        (false, false) => {
            assert!(
                not_run.starts_with(
                    "avx2 (untested here: the VPR AVX2 kernels and the simulator's AVX2 pass; \
                     Isa::Avx2 ran the wide-"
                ),
                "{summary}"
            );
            assert!(
                not_run.contains(&format!(", {untested_512} wide-")),
                "{summary}"
            );
        }
    }
}
