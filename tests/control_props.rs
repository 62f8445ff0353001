//! Property tests: no controller ever emits an illegal word, touches an uncontrolled bias, or
//! leaves its safety bounds, whatever the rate sequence.

use fastslow::control::{
    BiasBounds, CONTROLLED, Calibration, Controller, ControllerKind, FastLaw, FastSlow,
    FastSlowConfig, SlowLoop, SlowStep, WindowReport,
};
use fastslow::davis346::bias::{BiasAddress, BiasSet, BiasValue, CurrentModel, ladder_rung};
use proptest::prelude::*;

const M: CurrentModel = CurrentModel::Jaer;

/// Rates spread over eight decades (0.1 ev/s .. 10 Gev/s), plus exact zeros and the band edges.
fn rate() -> impl Strategy<Value = f64> {
    prop_oneof![
        (-1.0f64..10.0).prop_map(|e| 10f64.powf(e)),
        Just(0.0),
        Just(5e5),
        Just(2.5e6),
        Just(1e5),
        Just(1e6),
    ]
}

fn windows() -> impl Strategy<Value = Vec<(f64, bool)>> {
    prop::collection::vec((rate(), prop::bool::weighted(0.2)), 1..150)
}

fn report(i: u64, span_us: u64, rate: f64, undercounted: bool) -> WindowReport {
    let count = (rate * span_us as f64 / 1e6) as u64;
    let mut r = WindowReport::new(i, i * span_us, span_us, count, undercounted as u64);
    r.rate_hz = rate;
    r.noise_rate_hz = Some(rate * 0.3);
    r
}

/// Runs `c` over `seq`, checking every write with `check`; returns the writes seen.
fn drive(
    c: &mut dyn Controller,
    seq: &[(f64, bool)],
    mut check: impl FnMut(BiasAddress, u16) -> Result<(), TestCaseError>,
) -> Result<usize, TestCaseError> {
    let mut device = BiasSet::jaer_defaults();
    let mut n = 0;
    let start = c.start(&device);
    let span = c.window_us();
    let mut batches = vec![start];
    for (i, &(r, under)) in seq.iter().enumerate() {
        for w in batches.drain(..) {
            for &(b, word) in &w {
                prop_assert!(CONTROLLED.contains(&b), "{b} is not controlled");
                prop_assert!(BiasValue::decode(b, word).is_ok(), "{b} {word:#06x}");
                let cf = BiasValue::decode(b, word);
                prop_assert!(
                    matches!(cf, Ok(BiasValue::CoarseFine(c)) if c.enabled && c.fine >= 1)
                );
                check(b, word)?;
                device
                    .set_word(b, word)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
                n += 1;
            }
        }
        batches.push(c.on_window(&report(i as u64, span, r, under), &device));
    }
    Ok(n)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn every_preset_writes_only_legal_enabled_words(kind in 0usize..ControllerKind::ALL.len(), seq in windows()) {
        let mut c = ControllerKind::ALL[kind].build(None).unwrap();
        drive(c.as_mut(), &seq, |_, _| Ok(()))?;
    }

    #[test]
    fn fast_slow_never_leaves_random_bounds(
        rungs in prop::collection::vec((1u16..2040, 0u16..400), 5),
        refr in (760u16..1000, 20u16..300),
        reference in any::<bool>(),
        current_steps in any::<bool>(),
        slew in prop::option::of(1u16..40),
        calibrate in any::<bool>(),
        undercount in any::<bool>(),
        n in 1u32..6,
        seq in windows(),
    ) {
        let mut config = if reference { FastSlowConfig::reference_code() } else { FastSlowConfig::paper() };
        let bound = |lo: u16, width: u16| {
            let (c0, f0) = ladder_rung(lo);
            let (c1, f1) = ladder_rung((lo + width).min(2040));
            BiasBounds { min_amperes: M.current_amperes(c0, f0), max_amperes: M.current_amperes(c1, f1) }
        };
        let slow = [BiasAddress::PrBp, BiasAddress::PrSFBp, BiasAddress::OnBn, BiasAddress::OffBn];
        for (b, &(lo, w)) in slow.iter().zip(rungs.iter()) {
            config.bounds = config.bounds.with(*b, bound(lo, w));
        }
        config.bounds = config.bounds.with(BiasAddress::RefrBp, bound(refr.0, refr.1));
        config.slow = Some(SlowLoop {
            n_windows: n,
            step: if current_steps { SlowStep::PAPER_CURRENTS } else { SlowStep::FIVE_FINE },
            reset_on_opposite: !reference,
        });
        config.slew_limit_rungs = slew;
        config.calibration = calibrate.then(Calibration::default);
        config.undercount_throttle_only = undercount;
        if reference {
            prop_assert_eq!(config.fast, Some(FastLaw::REFERENCE_CODE));
        }
        let bounds = config.bounds;
        let Ok(mut c) = FastSlow::new(config) else {
            // Bounds that miss the fast law's coarse are refused up front; nothing to drive.
            return Ok(());
        };
        drive(&mut c, &seq, |b, word| {
            let cf = BiasValue::decode(b, word);
            let Ok(BiasValue::CoarseFine(cf)) = cf else { return Err(TestCaseError::fail("not CF")) };
            let a = cf.current_amperes(M);
            let bb = bounds.get(b, M);
            prop_assert!(bb.contains(a), "{b} {a:e} A outside [{:e}, {:e}]", bb.min_amperes, bb.max_amperes);
            Ok(())
        })?;
    }
}
