//! The order in which a step's events leave the simulator: by timestamp, ties by row, column,
//! polarity. A step's events all fall inside the step, so a counting sort on the µs offset
//! (one pass to count, one to place) plus a sort of the few events sharing a µs replaces a
//! comparison sort of the whole step.

use crate::events::Event;

/// The (t, y, x, polarity) order as one integer.
#[inline]
fn key(e: &Event) -> u128 {
    (e.t_us as u128) << 33 | (e.y as u128) << 17 | (e.x as u128) << 1 | e.polarity as u128
}

/// Appends `events` to `out` in (t_us, y, x, polarity) order. Events should lie in
/// [`t0_us`, `t0_us + span_us`) (then the counting sort is used; `counts` is its scratch space,
/// grown once); any outside fall back to a comparison sort, with the same result.
pub fn append_sorted(
    events: &[Event],
    t0_us: u64,
    span_us: usize,
    counts: &mut Vec<u32>,
    out: &mut Vec<Event>,
) {
    let base = out.len();
    let Some(&filler) = events.first() else {
        return;
    };
    let inside = |e: &Event| e.t_us >= t0_us && e.t_us - t0_us < span_us as u64;
    if !events.iter().all(inside) {
        out.extend_from_slice(events);
        out[base..].sort_unstable_by_key(key);
        return;
    }
    counts.clear();
    counts.resize(span_us + 1, 0);
    for e in events {
        counts[(e.t_us - t0_us) as usize + 1] += 1;
    }
    for b in 1..counts.len() {
        counts[b] += counts[b - 1];
    }
    // counts[b] = where µs bucket b starts.
    out.resize(base + events.len(), filler);
    for e in events {
        let slot = &mut counts[(e.t_us - t0_us) as usize];
        out[base + *slot as usize] = *e;
        *slot += 1;
    }
    // Now counts[b] = where bucket b ends; order the events that share a µs.
    let mut start = 0usize;
    for &end in &counts[..span_us] {
        let end = end as usize;
        if end - start > 1 {
            out[base + start..base + end].sort_unstable_by_key(key);
        }
        start = end;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    #[test]
    fn counting_sort_matches_the_comparison_sort() {
        let mut rng = super::super::rng::Rng::new(7);
        let mut events = Vec::new();
        for _ in 0..5000 {
            let pol = if rng.chance(0.5) {
                Polarity::On
            } else {
                Polarity::Off
            };
            events.push(Event::new(
                10_000 + rng.below(2000),
                rng.below(346) as u16,
                rng.below(260) as u16,
                pol,
            ));
        }
        // Many events in the same µs and duplicates.
        events.extend(std::iter::repeat_n(events[3], 5));
        let mut want = events.clone();
        want.sort_unstable_by_key(key);
        let (mut counts, mut out) = (Vec::new(), vec![events[0]]);
        append_sorted(&events, 10_000, 2000, &mut counts, &mut out);
        assert_eq!(&out[1..], &want[..], "appended after what was there");
        // An event outside the span: the fallback gives the same order.
        events.push(Event::new(9_999, 1, 1, Polarity::On));
        let mut want = events.clone();
        want.sort_unstable_by_key(key);
        let mut out = Vec::new();
        append_sorted(&events, 10_000, 2000, &mut counts, &mut out);
        assert_eq!(out, want);
        append_sorted(&[], 0, 10, &mut counts, &mut out);
        assert_eq!(out, want);
    }
}
