use super::*;
use crate::davis346::bias::BiasValue;

use BiasAddress::{OffBn, OnBn, PrBp, PrSFBp, RefrBp};

fn apply(device: &mut BiasSet, writes: &BiasWrites) {
    for &(b, w) in writes {
        BiasValue::decode(b, w).unwrap();
        device.set_word(b, w).unwrap();
    }
}

fn fine(device: &BiasSet, b: BiasAddress) -> u8 {
    device.coarse_fine(b).unwrap().fine
}

fn cf(device: &BiasSet, b: BiasAddress) -> (u8, u8) {
    let c = device.coarse_fine(b).unwrap();
    (c.coarse, c.fine)
}

/// A controller and a device after its start-up writes.
fn started(config: FastSlowConfig) -> (FastSlow, BiasSet) {
    let mut c = FastSlow::new(config).unwrap();
    let mut d = BiasSet::jaer_defaults();
    let w = c.start(&d);
    apply(&mut d, &w);
    (c, d)
}

/// Feeds one window at `rate` and applies the writes; returns them.
fn step(c: &mut FastSlow, d: &mut BiasSet, i: u64, rate: f64) -> BiasWrites {
    let w = c.on_window(&WindowReport::at_rate(i, rate), d);
    apply(d, &w);
    w
}

const RATES: [f64; 9] = [3e5, 5e5, 1e6, 1.5e6, 2e6, 2.46e6, 2.47e6, 2.5e6, 3e6];

#[test]
fn reference_law_matches_the_published_test_vectors() {
    let expect = [57u8, 57, 43, 30, 17, 5, 4, 4, 4];
    for (r, s) in RATES.into_iter().zip(expect) {
        assert_eq!(reference_fine(r, (5e5, 2.5e6), 4, 57), s, "R = {r:e} ev/s");
    }
}

#[test]
fn reference_law_rails_are_asymmetric() {
    let f = |r| reference_fine(r, (5e5, 2.5e6), 4, 57);
    // Top rail iff R <= R-; bottom rail from ~2.4623 MEv/s, not 2.5 MEv/s.
    assert_eq!(f(5e5), 57);
    assert_eq!(f(500_100.0), 56);
    assert_eq!(f(2.4622e6), 5);
    assert_eq!(f(2.4623e6), 4);
    assert_eq!(f(0.0), 57);
    assert_eq!(f(1e9), 4);
}

#[test]
fn reference_preset_applies_the_test_vectors_on_the_device() {
    let expect = [57u8, 57, 43, 30, 17, 5, 4, 4, 4];
    for (r, s) in RATES.into_iter().zip(expect) {
        let (mut c, mut d) = started(FastSlowConfig::reference_code());
        step(&mut c, &mut d, 0, r);
        assert_eq!(cf(&d, RefrBp), (4, s), "R = {r:e}");
    }
}

#[test]
fn paper_law_quantised_table() {
    // Eq. 3 + Eq. 4 at coarse 4 (fine = round(B_r / 189.9 pA)), the table of controllers.md §3.
    let expect = [
        (3e5, 54u8),
        (5e5, 54),
        (1e6, 41),
        (1.5e6, 29),
        (2e6, 16),
        (2.46e6, 5),
        (2.47e6, 5),
        (2.5e6, 4),
        (3e6, 4),
    ];
    for (r, s) in expect {
        let (mut c, mut d) = started(FastSlowConfig::paper());
        step(&mut c, &mut d, 0, r);
        assert_eq!(cf(&d, RefrBp), (4, s), "R = {r:e}");
    }
}

#[test]
fn paper_law_is_monotone_and_clamped_across_its_boundaries() {
    let (mut c, mut d) = started(FastSlowConfig::paper());
    let mut last = u8::MAX;
    let mut r = 0.0;
    let mut i = 0;
    while r < 5e6 {
        step(&mut c, &mut d, i, r);
        let (coarse, f) = cf(&d, RefrBp);
        assert_eq!(coarse, 4);
        assert!((4..=54).contains(&f), "R = {r}: fine {f}");
        assert!(f <= last, "decreasing in R");
        last = f;
        r += 12_345.0;
        i += 1;
    }
    assert_eq!(last, 4);
    // The currents at the rails are the paper's bounds within one fine step.
    let m = CurrentModel::Jaer;
    assert!((m.current_amperes(4, 54) - 10.25e-9).abs() < 0.1e-9);
    assert!((m.current_amperes(4, 4) - 759.37e-12).abs() < 1e-12);
}

#[test]
fn start_writes_the_paper_initial_biases_only() {
    let mut c = FastSlow::new(FastSlowConfig::paper()).unwrap();
    let d = BiasSet::jaer_defaults();
    let w = c.start(&d);
    let written: Vec<_> = w.as_slice().iter().map(|x| x.0).collect();
    assert_eq!(written, vec![PrBp, PrSFBp, OnBn, OffBn]);
    assert_eq!(w.word(PrBp), Some(0x177D));
    assert_eq!(w.word(PrSFBp), Some(0x020D));
    assert_eq!(w.word(OnBn), Some(0x63FF));
    assert_eq!(w.word(OffBn), Some(0x2A8F));
}

#[test]
fn paper_slow_step_after_exactly_n_railed_windows() {
    let (mut c, mut d) = started(FastSlowConfig::paper());
    for i in 0..4 {
        let w = step(&mut c, &mut d, i, 3e5);
        assert_eq!(w.word(PrBp), None, "window {i}");
    }
    assert_eq!(c.counters(), (4, 0));
    let w = step(&mut c, &mut d, 4, 3e5);
    assert_eq!(w.len(), 4, "four slow biases; RefrBp already at its rail");
    assert_eq!(cf(&d, PrBp), (1, 124));
    assert_eq!(cf(&d, PrSFBp), (0, 37));
    assert_eq!(cf(&d, OnBn), (6, 58));
    assert_eq!(cf(&d, OffBn), (2, 173));
    assert_eq!(c.counters(), (0, 0), "counter restarts");
    for i in 5..9 {
        assert!(step(&mut c, &mut d, i, 3e5).is_empty());
    }
    step(&mut c, &mut d, 9, 3e5);
    assert_eq!(cf(&d, PrBp), (1, 129));
    assert_eq!(c.slow_steps(), 2);
}

#[test]
fn paper_slow_step_down_when_too_many_events() {
    let (mut c, mut d) = started(FastSlowConfig::paper());
    for i in 0..5 {
        step(&mut c, &mut d, i, 3e6);
    }
    assert_eq!(cf(&d, RefrBp), (4, 4));
    assert_eq!(cf(&d, PrBp), (1, 114));
    assert_eq!(cf(&d, PrSFBp), (0, 27));
    assert_eq!(cf(&d, OnBn), (6, 68));
    assert_eq!(cf(&d, OffBn), (2, 163));
}

#[test]
fn paper_band_edges_are_not_saturated() {
    // Eqs. 5–6 use strict inequalities: R = R− or R = R+ is in band.
    for r in [5e5, 2.5e6] {
        let (mut c, mut d) = started(FastSlowConfig::paper());
        for i in 0..20 {
            step(&mut c, &mut d, i, r);
        }
        assert_eq!(c.slow_steps(), 0, "R = {r:e}");
        assert_eq!(c.counters(), (0, 0));
    }
    // Just outside: saturated.
    let (mut c, mut d) = started(FastSlowConfig::paper());
    for i in 0..5 {
        step(&mut c, &mut d, i, 499_999.0);
    }
    assert_eq!(c.slow_steps(), 1);
}

#[test]
fn an_in_band_window_resets_the_count() {
    let (mut c, mut d) = started(FastSlowConfig::paper());
    for i in 0..4 {
        step(&mut c, &mut d, i, 3e5);
    }
    step(&mut c, &mut d, 4, 1e6);
    assert_eq!(c.counters(), (0, 0));
    for i in 5..9 {
        step(&mut c, &mut d, i, 3e5);
    }
    assert_eq!(c.slow_steps(), 0);
}

#[test]
fn opposite_rail_resets_in_the_paper_but_not_in_the_reference_code() {
    let (mut c, mut d) = started(FastSlowConfig::paper());
    for (i, r) in [3e5, 3e5, 3e6, 3e5, 3e5].into_iter().enumerate() {
        step(&mut c, &mut d, i as u64, r);
    }
    assert_eq!(c.counters(), (2, 0));
    let (mut c, mut d) = started(FastSlowConfig::reference_code());
    step(&mut c, &mut d, 0, 3e5);
    step(&mut c, &mut d, 1, 3e6);
    assert_eq!(c.counters(), (1, 1));
    let w = step(&mut c, &mut d, 2, 3e5);
    assert!(w.word(PrBp).is_some(), "second top-rail window steps");
    assert_eq!(cf(&d, PrBp), (1, 124));
}

#[test]
fn reference_slow_loop_check() {
    // Two consecutive top-rail windows: exactly one +5/+5/−5/+5 step.
    let (mut c, mut d) = started(FastSlowConfig::reference_code());
    assert!(step(&mut c, &mut d, 0, 4e5).word(PrBp).is_none());
    let w = step(&mut c, &mut d, 1, 5e5);
    assert_eq!(w.len(), 4, "four slow biases; RefrBp already 57");
    assert_eq!(fine(&d, PrBp), 124);
    assert_eq!(fine(&d, PrSFBp), 37);
    assert_eq!(fine(&d, OnBn), 58);
    assert_eq!(fine(&d, OffBn), 173);
    // With N = 1 the step and the RefrBp change share a window: slow biases go first.
    let (mut c, mut d) = started(FastSlowConfig::reference_code().with_n(1));
    let w = step(&mut c, &mut d, 0, 4e5);
    assert_eq!(w.len(), 5);
    assert_eq!(w.as_slice()[4], (RefrBp, 0x439D), "fine 57 sent last");
    // One non-railed window in between resets the count.
    let (mut c, mut d) = started(FastSlowConfig::reference_code());
    step(&mut c, &mut d, 0, 4e5);
    step(&mut c, &mut d, 1, 1e6);
    step(&mut c, &mut d, 2, 4e5);
    assert_eq!(fine(&d, PrBp), 119);
    // Bottom rail from 2.4623 MEv/s.
    let (mut c, mut d) = started(FastSlowConfig::reference_code());
    step(&mut c, &mut d, 0, 2.47e6);
    step(&mut c, &mut d, 1, 2.47e6);
    assert_eq!(fine(&d, PrBp), 114);
}

#[test]
fn fines_are_clamped_without_wind_up() {
    let (mut c, mut d) = started(FastSlowConfig::reference_code());
    // 60 top-rail windows = 30 steps: OnBn would reach 63 − 150 < 0 unclamped.
    for i in 0..60 {
        step(&mut c, &mut d, i, 1e5);
    }
    assert_eq!(cf(&d, OnBn), (6, 1));
    assert_eq!(cf(&d, PrBp), (1, 255));
    assert_eq!(cf(&d, PrSFBp), (0, 182));
    // One opposite step moves straight off the bound.
    step(&mut c, &mut d, 60, 3e6);
    step(&mut c, &mut d, 61, 3e6);
    assert_eq!(cf(&d, OnBn), (6, 6));
    assert_eq!(cf(&d, PrBp), (1, 250));
}

#[test]
fn safety_bounds_stop_the_slow_loop() {
    let m = CurrentModel::Jaer;
    let mut config = FastSlowConfig::reference_code();
    let pr_max = m.current_amperes(1, 131);
    config.bounds = config.bounds.with(
        PrBp,
        BiasBounds {
            min_amperes: m.current_amperes(1, 100),
            max_amperes: pr_max,
        },
    );
    let (mut c, mut d) = started(config);
    for i in 0..20 {
        step(&mut c, &mut d, i, 1e5);
    }
    assert_eq!(cf(&d, PrBp), (1, 131));
    assert!(d.current_amperes(PrBp, m).unwrap() <= pr_max);
}

#[test]
fn ablations_move_only_their_loops() {
    let rates = [1e5, 3e5, 1e6, 3e6, 5e6, 0.0];
    let run = |a: Ablation| {
        let (mut c, mut d) = started(FastSlowConfig::ablation(a));
        let mut touched = Vec::new();
        for i in 0..60u64 {
            let w = step(&mut c, &mut d, i, rates[(i / 6) as usize % rates.len()]);
            touched.extend(w.as_slice().iter().map(|x| x.0));
        }
        touched.sort();
        touched.dedup();
        touched
    };
    assert!(run(Ablation::Constant).is_empty());
    assert_eq!(run(Ablation::Fast), vec![RefrBp]);
    assert_eq!(run(Ablation::Slow), vec![OnBn, OffBn, PrBp, PrSFBp]);
    assert_eq!(
        run(Ablation::FastSlow),
        vec![OnBn, OffBn, PrBp, PrSFBp, RefrBp]
    );
}

#[test]
fn slow_only_uses_the_rate_alone() {
    let (mut c, mut d) = started(FastSlowConfig::ablation(Ablation::Slow));
    for i in 0..5 {
        step(&mut c, &mut d, i, 3e6);
    }
    assert_eq!(c.slow_steps(), 1);
    assert_eq!(cf(&d, RefrBp), (4, 25), "RefrBp held at jAER's value");
}

#[test]
fn n_presets_wait_n_windows() {
    for n in [2u32, 5, 7, 10] {
        let (mut c, mut d) = started(FastSlowConfig::paper().with_n(n));
        for i in 0..(n - 1) as u64 {
            step(&mut c, &mut d, i, 3e5);
        }
        assert_eq!(c.slow_steps(), 0, "N = {n}");
        step(&mut c, &mut d, n as u64, 3e5);
        assert_eq!(c.slow_steps(), 1, "N = {n}");
    }
}

#[test]
fn slew_limit_moves_refrbp_gradually_and_delays_the_slow_loop() {
    let mut config = FastSlowConfig::paper();
    config.slew_limit_rungs = Some(DEFAULT_SLEW_RUNGS);
    let (mut c, mut d) = started(config);
    let mut i = 0;
    loop {
        let before = cf(&d, RefrBp);
        step(&mut c, &mut d, i, 1e5);
        let after = cf(&d, RefrBp);
        let moved = ladder_index(after.0, after.1).abs_diff(ladder_index(before.0, before.1));
        assert!(moved <= DEFAULT_SLEW_RUNGS, "window {i}: {moved} rungs");
        assert!(moved > 0 || after.1 == 54);
        if after.1 == 54 {
            break;
        }
        assert_eq!(c.counters(), (0, 0), "not railed while still slewing");
        i += 1;
        assert!(i < 30);
    }
    assert!(i >= 5, "25 -> 54 takes several windows, took {i}");
    assert_eq!(c.counters(), (1, 0));
}

#[test]
fn calibration_holds_then_recentres_the_band() {
    let mut config = FastSlowConfig::paper();
    config.calibration = Some(Calibration::default());
    let (mut c, mut d) = started(config.clone());
    for (i, r) in [1e5, 2e5, 3e5, 2e5].into_iter().enumerate() {
        assert!(step(&mut c, &mut d, i as u64, r).is_empty());
    }
    let (lo, hi) = c.band_hz().unwrap();
    assert!(((lo * hi).sqrt() - 2e5).abs() < 1e-6 && (hi / lo - 5.0).abs() < 1e-9);
    // At the measured rate the fast loop now sits mid-range, not on a rail.
    step(&mut c, &mut d, 4, 2e5);
    let f = fine(&d, RefrBp);
    assert!((20..=40).contains(&f), "fine {f}");
    // Below 1 kEv/s the band is left alone.
    let (mut c, mut d) = started(config);
    for i in 0..4 {
        step(&mut c, &mut d, i, 500.0);
    }
    assert_eq!(c.band_hz(), Some((5e5, 2.5e6)));
}

#[test]
fn undercounted_windows_only_throttle() {
    let mut config = FastSlowConfig::paper();
    config.undercount_throttle_only = true;
    let (mut c, mut d) = started(config);
    let under = |i: u64, rate: f64| {
        let mut r = WindowReport::at_rate(i, rate);
        r.dropped = 1000;
        r
    };
    // Low measured rate, but events were dropped: RefrBp must not rise, no opening slow step.
    for i in 0..10 {
        let w = c.on_window(&under(i, 1e5), &d);
        apply(&mut d, &w);
        assert!(w.is_empty(), "window {i}: {w:?}");
    }
    assert_eq!(cf(&d, RefrBp), (4, 25));
    // High measured rate while undercounted: throttling is allowed.
    for i in 10..15 {
        let w = c.on_window(&under(i, 3e6), &d);
        apply(&mut d, &w);
    }
    assert_eq!(cf(&d, RefrBp), (4, 4));
    assert_eq!(c.slow_steps(), 1);
    assert_eq!(cf(&d, PrBp), (1, 114));
}

#[test]
fn current_steps_requantise_and_always_move() {
    let mut config = FastSlowConfig::paper();
    config.slow = Some(SlowLoop {
        n_windows: 1,
        step: SlowStep::PAPER_CURRENTS,
        reset_on_opposite: true,
    });
    let (mut c, mut d) = started(config);
    let m = CurrentModel::Jaer;
    let mut last = d.current_amperes(PrBp, m).unwrap();
    for i in 0..100 {
        step(&mut c, &mut d, i, 1e5);
        let now = d.current_amperes(PrBp, m).unwrap();
        assert!(now > last, "step {i}: {now:e} <= {last:e}");
        last = now;
    }
    // 100 steps of 1.85 pA from 44.16 pA would reach 229 pA; above 94.6 pA the coarse is 2,
    // whose fine code is 2.97 pA, so re-quantised steps there are a whole code: ~310 pA.
    assert!(last > 229e-12 && last < 350e-12, "{last:e}");
}

#[test]
fn bad_configs_are_refused() {
    let mut c = FastSlowConfig::paper();
    c.rate_low_hz = 3e6;
    assert!(matches!(
        FastSlow::new(c),
        Err(ControlError::BadBand { .. })
    ));
    assert!(FastSlow::new(FastSlowConfig::paper().with_n(0)).is_err());
    let mut c = FastSlowConfig::paper();
    c.fast = Some(FastLaw::FineCode {
        fine_min: 9,
        fine_max: 9,
    });
    assert!(FastSlow::new(c).is_err());
}

/// Each condition of [`FastSlowConfig::validate`] refuses a configuration that breaks it alone,
/// at its boundary (the values next to the boundary are accepted).
#[test]
fn each_bad_parameter_alone_is_refused_at_its_boundary() {
    let ok = |c: FastSlowConfig| c.validate().is_ok();
    assert!(ok(FastSlowConfig::paper()));
    assert!(ok(FastSlowConfig::robust()));
    // The band: R− < R+.
    let mut c = FastSlowConfig::paper();
    c.rate_low_hz = c.rate_high_hz;
    assert!(!ok(c));
    // The fast law's RefrBp range: 0 < min < max.
    let law = |min_amperes: f64, max_amperes: f64| {
        let mut c = FastSlowConfig::paper();
        c.fast = Some(FastLaw::Current {
            min_amperes,
            max_amperes,
            coarse: 4,
        });
        c
    };
    assert!(ok(law(759.37e-12, 10.25e-9)));
    assert!(!ok(law(0.0, 10.25e-9)));
    assert!(!ok(law(1e-9, 1e-9)));
    assert!(!ok(law(f64::NAN, 10.25e-9)));
    assert!(!ok(law(759.37e-12, f64::INFINITY)));
    // Start-up calibration: windows ≥ 1, span ratio > 1, minimum rate ≥ 0.
    let cal = |windows: u32, span_ratio: f64, min_rate_hz: f64| {
        let mut c = FastSlowConfig::paper();
        c.calibration = Some(Calibration {
            windows,
            min_rate_hz,
            span_ratio,
        });
        c
    };
    assert!(ok(cal(1, 1.001, 0.0)));
    assert!(!ok(cal(0, 5.0, 1e3)));
    assert!(!ok(cal(4, 1.0, 1e3)));
    assert!(!ok(cal(4, 5.0, -1.0)));
}
