//! Tests of the whole pixel integration (pass, events and cutoff together).

use wide::f32x8;

use super::*;
use crate::events::{Event, PIXELS, Polarity};
use crate::simd::Isa;

/// A state whose pixels all start at log intensity `l`, memorised level equal to it.
fn flat(l: f32, theta: f64) -> PixelState {
    let init = vec![l; PIXELS];
    let slots: Vec<u32> = (0..PIXELS as u32).collect();
    let mut s = PixelState::new(1, &init, &slots, |_| 0.5);
    s.mismatch_on.iter_mut().for_each(|m| *m = 0.0);
    s.mismatch_off.iter_mut().for_each(|m| *m = 0.0);
    s.refr_factor.iter_mut().for_each(|m| *m = 1.0);
    s.set_thresholds(theta, theta);
    for (q, &l) in init.iter().enumerate() {
        s.set_reference(q, l, 0.0);
    }
    s
}

/// Names the pass kernels test `test` compares and those this CPU cannot run.
fn announce(test: &str) {
    eprintln!("{test}: {}", crate::simd::coverage_summary());
}

/// One step of `s` with input `next`, by the portable kernel and (where the CPU has them) the
/// AVX2 and AVX-512 kernels on copies, which must agree bit for bit (the events after the
/// step's sort: the AVX-512 event path emits a step's events in another order).
fn step_both(
    s: &mut PixelState,
    p: &StepParams,
    next: &[f32],
    out: &mut Vec<Event>,
    c: &mut IntegratorCounts,
) {
    let twins: Vec<_> = [Isa::Avx2, Isa::Avx512]
        .into_iter()
        .filter(|k| k.is_native())
        .map(|k| {
            let mut t = s.clone();
            t.set_isa(k);
            (k, t, out.clone(), *c)
        })
        .collect();
    let before = out.len();
    s.set_isa(Isa::Portable);
    s.step(p, &mut SliceInput(next), out, c);
    let sorted = |v: &[Event]| {
        let mut v = v.to_vec();
        v.sort_unstable_by_key(|e| (e.t_us, e.y, e.x, e.polarity as u8));
        v
    };
    for (kernel, mut t, mut t_out, mut t_c) in twins {
        t.step(p, &mut SliceInput(next), &mut t_out, &mut t_c);
        assert_eq!(&t_out[..before], &out[..before]);
        assert_eq!(
            sorted(&t_out[before..]),
            sorted(&out[before..]),
            "events of {}",
            kernel.name()
        );
        assert_eq!(t_c, *c, "{}", kernel.name());
        assert_same_state(&t, s, kernel);
    }
}

/// Every field of two states agrees bit for bit.
fn assert_same_state(a: &PixelState, b: &PixelState, kernel: Isa) {
    for (x, y) in [
        (&a.lp, &b.lp),
        (&a.input, &b.input),
        (&a.on_level, &b.on_level),
        (&a.off_level, &b.off_level),
        (&a.refr_rem_us, &b.refr_rem_us),
        (&a.beta, &b.beta),
        (&a.alpha, &b.alpha),
        (&a.cutoff_log, &b.cutoff_log),
    ] {
        assert!(
            x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{}",
            kernel.name()
        );
    }
    assert_eq!(a.refractory_lanes, b.refractory_lanes, "{}", kernel.name());
    assert_eq!(a.cells, b.cells, "{}", kernel.name());
}

/// Step parameters of a photoreceptor with cutoff `f_bias_hz`, no transient.
pub(super) fn params(h_us: f64, f_bias_hz: f64) -> StepParams {
    let h_s = h_us * 1e-6;
    StepParams {
        t0_us: 0.0,
        h_us,
        beta_bias: (1.0 / (core::f64::consts::TAU * h_s * f_bias_hz)) as f32,
        beta_photo: 0.0,
        kick0: 0.0,
        kick_tau_us: 1000.0,
        kick_decay: (-h_us / 1000.0f64).exp() as f32,
        cutoff_refresh_period: 1,
        cutoff_refresh_phase: 0,
        cutoff_refresh_all: true,
    }
}

/// Drives pixel 0 with a ramp of `rate` ln units/s for `ms` steps of 1 ms.
fn ramp(s: &mut PixelState, rate: f64, ms: usize, f_bias: f64, refr: f64) -> Vec<Event> {
    s.set_refractory(refr, 0.0);
    let mut out = Vec::new();
    let mut c = IntegratorCounts::default();
    let mut next = s.input.clone();
    for k in 0..ms {
        let mut p = params(1000.0, f_bias);
        p.t0_us = k as f64 * 1000.0;
        next[0] += (rate * 1e-3) as f32;
        step_both(s, &p, &next, &mut out, &mut c);
    }
    out.retain(|e| e.x == 0 && e.y == 0);
    out
}

#[test]
fn ideal_pixel_counts_contrast_over_threshold() {
    announce("ideal_pixel_counts_contrast_over_threshold");
    // Fast photoreceptor, no refractory: a rise of 1.0 ln gives floor(1.0 / 0.2) = 5 ON events.
    let mut s = flat(5.0, 0.2);
    let ev = ramp(&mut s, 10.0, 100, 1e6, 0.0);
    assert_eq!(ev.len(), 5);
    assert!(ev.iter().all(|e| e.polarity == Polarity::On));
    // Halving θ doubles the count.
    let mut s = flat(5.0, 0.1);
    assert_eq!(ramp(&mut s, 10.0, 100, 1e6, 0.0).len(), 10);
}

#[test]
fn crossing_times_are_accurate_within_a_step() {
    announce("crossing_times_are_accurate_within_a_step");
    // Ramp of 10 ln/s through a fast photoreceptor (τ = 0.16 µs): the k-th crossing of
    // θ = 0.2 happens at k · 20 ms (+ lag τ); timestamps must be within a few µs.
    let mut s = flat(5.0, 0.2);
    let ev = ramp(&mut s, 10.0, 100, 1e6, 0.0);
    for (k, e) in ev.iter().enumerate() {
        let expect = (k + 1) as f64 * 20_000.0;
        assert!(
            (e.t_us as f64 - expect).abs() <= 3.0,
            "event {k} at {} µs",
            e.t_us
        );
    }
    // A slow photoreceptor (f3dB = 20 Hz, τ = 7.96 ms) lags a ramp by τ in steady state.
    let mut s = flat(5.0, 0.2);
    let ev = ramp(&mut s, 10.0, 300, 20.0, 0.0);
    let tau_us = 1e6 / (core::f64::consts::TAU * 20.0);
    let last = ev.last().unwrap();
    let k = ev.len() as f64;
    // Exact solution for a ramp from rest: lp(t) − L0 = r(t − τ(1 − e^(−t/τ))).
    let t = last.t_us as f64;
    let lp = 10.0 * (t - tau_us * (1.0 - (-t / tau_us).exp())) * 1e-6;
    assert!((lp - 0.2 * k).abs() < 1e-3, "lp {lp} vs {}", 0.2 * k);
}

#[test]
fn step_response_reaches_63_percent_after_tau() {
    announce("step_response_reaches_63_percent_after_tau");
    let f = 50.0;
    let tau_us = 1e6 / (core::f64::consts::TAU * f);
    let mut s = flat(5.0, 10.0);
    let mut next = s.input.clone();
    next.iter_mut().for_each(|v| *v += 1.0);
    let mut out = Vec::new();
    let mut c = IntegratorCounts::default();
    // First step carries the jump (sub-stepped), then hold.
    let mut t = 0.0;
    let h = 100.0f64;
    while t < tau_us - 1e-9 {
        let mut p = params(h.min(tau_us - t), f);
        p.t0_us = t;
        p.beta_bias = (1.0 / (core::f64::consts::TAU * p.h_us * 1e-6 * f)) as f32;
        step_both(&mut s, &p, &next, &mut out, &mut c);
        t += p.h_us;
    }
    // The jump happened within the first 100 µs, so compare with 1 − e^(−(τ − 50 µs)/τ).
    let got = s.lp[0] - 5.0;
    let expect = 1.0 - (-(tau_us - 50.0) / tau_us).exp();
    assert!((got as f64 - expect).abs() < 0.01, "{got} vs {expect}");
}

#[test]
fn refractory_caps_the_rate_and_loses_change() {
    announce("refractory_caps_the_rate_and_loses_change");
    // 100 ln/s with θ 0.2 wants 500 ev/s; a 10 ms refractory allows ≤ 100 ev/s.
    let mut s = flat(5.0, 0.2);
    let ev = ramp(&mut s, 100.0, 200, 1e6, 10_000.0);
    assert!(ev.len() <= 21, "{}", ev.len());
    assert!(ev.len() >= 15, "{}", ev.len());
    for w in ev.windows(2) {
        assert!(w[1].t_us - w[0].t_us >= 9_999, "{:?}", w);
    }
    let mut s = flat(5.0, 0.2);
    assert!(ramp(&mut s, 100.0, 200, 1e6, 0.0).len() >= 99);
}

#[test]
fn transient_kick_fires_pixels_near_threshold() {
    announce("transient_kick_fires_pixels_near_threshold");
    let mut s = flat(5.0, 0.2);
    // Half the pixels sit 0.15 above their memorised level.
    for p in 0..PIXELS / 2 {
        let r = s.cells[p].reference;
        s.set_reference(p, r - 0.15, 0.0);
    }
    s.coupling.iter_mut().for_each(|c| *c = 1.0);
    let next = s.input.clone();
    let mut p = params(1000.0, 1e3);
    p.kick0 = 0.1;
    p.kick_tau_us = 3000.0;
    p.kick_decay = (-1000.0f64 / 3000.0).exp() as f32;
    let mut out = Vec::new();
    let mut c = IntegratorCounts::default();
    step_both(&mut s, &p, &next, &mut out, &mut c);
    assert_eq!(out.len(), PIXELS / 2);
    assert!(out.iter().all(|e| e.t_us < 5));
}

/// Every slot's comparator levels and refractory flag agree with its memorised level,
/// thresholds and refractory time (what the vector pass reads instead of them).
fn assert_consistent(s: &PixelState) {
    for (q, c) in s.cells.iter().enumerate() {
        let flagged = s.refractory_lanes[q / LANES] & (1 << (q % LANES)) != 0;
        assert_eq!(flagged, s.refr_rem_us[q] > 0.0, "slot {q}");
        if !flagged {
            assert_eq!(s.on_level[q], c.reference + c.theta_on, "slot {q}");
            assert_eq!(s.off_level[q], c.reference - c.theta_off, "slot {q}");
        }
    }
}

#[test]
fn comparator_levels_and_refractory_flags_track_the_direct_values() {
    announce("comparator_levels_and_refractory_flags_track_the_direct_values");
    let mut s = flat(5.0, 0.2);
    assert_consistent(&s);
    // Ramps of different rates and signs per pixel, a refractory period that spans steps,
    // and a threshold change midway.
    s.set_refractory(1500.0, 0.0);
    let mut out = Vec::new();
    let mut c = IntegratorCounts::default();
    let mut next = s.input.clone();
    for k in 0..40 {
        let mut p = params(1000.0, 300.0);
        p.t0_us = k as f64 * 1000.0;
        for (q, v) in next.iter_mut().enumerate() {
            *v += ((q % 7) as f32 - 3.0) * 0.02;
        }
        step_both(&mut s, &p, &next, &mut out, &mut c);
        assert_consistent(&s);
        if k == 20 {
            s.set_thresholds(0.15, 0.25);
            assert_consistent(&s);
        }
    }
    assert!(out.len() > PIXELS, "{} events", out.len());
}

#[test]
fn cached_cutoff_is_kept_only_while_the_intensity_stays_within_tolerance() {
    announce("cached_cutoff_is_kept_only_while_the_intensity_stays_within_tolerance");
    let mut s = flat(5.0, 10.0);
    let mut out = Vec::new();
    let mut c = IntegratorCounts::default();
    let mut p = params(1000.0, 200.0);
    p.beta_photo = 40.0;
    let mut next = s.input.clone();
    step_both(&mut s, &p, &next, &mut out, &mut c);
    let p0 = p;
    let table = s.cutoff_table.clone();
    let direct = |l0: f32, l1: f32| {
        let (b, a) = table.cutoff(&p0, f32x8::splat(l0), f32x8::splat(l1));
        (b.to_array()[0], a.to_array()[0])
    };
    assert_eq!((s.beta[0], s.alpha[0]), direct(5.0, 5.0));
    // A refresh step in which group 0 moves less than the tolerance and group 1 more.
    p.cutoff_refresh_all = false;
    next[..8]
        .iter_mut()
        .for_each(|v| *v += 0.5 * CUTOFF_LOG_TOLERANCE);
    next[8] += 4.0 * CUTOFF_LOG_TOLERANCE;
    next[9] += 0.5 * CUTOFF_LOG_TOLERANCE;
    let (l1_0, l1_8, l1_9) = (next[0], next[8], next[9]);
    step_both(&mut s, &p, &next, &mut out, &mut c);
    assert_eq!((s.beta[0], s.alpha[0]), direct(5.0, 5.0), "kept");
    assert_ne!((s.beta[0], s.alpha[0]), direct(5.0, l1_0));
    assert_eq!((s.beta[8], s.alpha[8]), direct(5.0, l1_8), "recomputed");
    assert_eq!(
        (s.beta[9], s.alpha[9]),
        direct(5.0, l1_9),
        "lane of a moved group"
    );
    assert!(s.beta[8] < s.beta[0], "brighter is faster");
}

#[test]
fn event_paths_agree_on_releases_kicks_repeats_and_the_cap() {
    announce("event_paths_agree_on_releases_kicks_repeats_and_the_cap");
    // A mix that exercises every branch of the event path: pixels with tiny thresholds and no
    // refractory period (hundreds of crossings in a step: the per-step cap), pixels released
    // from a refractory period inside the step, ramps of both signs, and a decaying kick.
    let mut s = flat(5.0, 0.2);
    s.set_refractory(700.0, 50.0);
    for q in 0..PIXELS {
        s.coupling[q] = 0.5 + (q % 5) as f32 * 0.25;
        let r = s.cells[q].reference;
        match q % 11 {
            0 if q < 2000 => {
                let c = &mut s.cells[q];
                (c.refractory_us, c.theta_on, c.theta_off) = (0.0, 5e-4, 5e-4);
                s.set_reference(q, r, 0.0);
            }
            1 | 2 => s.set_reference(q, 0.05, 300.0 + (q % 13) as f32 * 100.0),
            3 => s.set_reference(q, r + 0.19, 0.0),
            _ => {}
        }
    }
    let mut out = Vec::new();
    let mut c = IntegratorCounts::default();
    let mut next = s.input.clone();
    for k in 0..6 {
        let mut p = params(1000.0, 400.0);
        p.t0_us = k as f64 * 1000.0;
        p.beta_photo = 3.0;
        if k == 2 {
            p.kick0 = 0.08;
            p.kick_tau_us = 1500.0;
            p.kick_decay = (-1000.0f64 / 1500.0).exp() as f32;
        }
        for (q, v) in next.iter_mut().enumerate() {
            *v += ((q % 9) as f32 - 4.0) * 0.05;
        }
        step_both(&mut s, &p, &next, &mut out, &mut c);
    }
    assert!(c.capped > 0, "{c:?}");
    assert!(out.len() > PIXELS, "{} events", out.len());
}
