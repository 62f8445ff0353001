//! Latency histograms in µs (HdrHistogram) and their report formats.
//!
//! A [`LatencyHistogram`] is allocated once, up front, with a fixed range of 1 µs to 60 s at 3
//! significant digits; recording never allocates and never fails (values past the range saturate
//! at the top and are counted), so it can sit on a real-time path.

use std::fmt::Write as _;
use std::io;

use hdrhistogram::Histogram;

/// Largest latency a histogram resolves, in µs (60 s); larger values saturate and are counted.
pub const MAX_TRACKED_US: u64 = 60_000_000;

/// One latency distribution, in µs.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    name: &'static str,
    histogram: Histogram<u64>,
    saturated: u64,
}

impl LatencyHistogram {
    /// An empty histogram called `name` (used as the `.hgrm` file stem and the summary row).
    pub fn new(name: &'static str) -> Self {
        let histogram = Histogram::new_with_bounds(1, MAX_TRACKED_US, 3)
            .unwrap_or_else(|_| unreachable!("1..60e6 at 3 digits is a valid range"));
        Self {
            name,
            histogram,
            saturated: 0,
        }
    }

    /// The histogram's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Records one latency of `us` µs. Allocation-free; a value of 0 is recorded as 1 µs (the
    /// resolution), a value above [`MAX_TRACKED_US`] as the maximum and counted as saturated.
    #[inline]
    pub fn record_us(&mut self, us: u64) {
        if us > MAX_TRACKED_US {
            self.saturated += 1;
        }
        self.histogram.saturating_record(us.max(1));
    }

    /// Records a dimensionless count (e.g. a queue depth) exactly, 0 included. Allocation-free.
    #[inline]
    pub fn record_count(&mut self, n: u64) {
        if n > MAX_TRACKED_US {
            self.saturated += 1;
        }
        self.histogram.saturating_record(n);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.histogram.len()
    }

    /// Values that exceeded [`MAX_TRACKED_US`].
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// The value at quantile `q` (0..=1) in µs, 0 when empty.
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.count() == 0 {
            return 0;
        }
        self.histogram.value_at_quantile(q)
    }

    /// The largest value recorded in µs (at histogram resolution), 0 when empty.
    pub fn max_us(&self) -> u64 {
        if self.count() == 0 {
            return 0;
        }
        self.histogram.max()
    }

    /// Mean in µs, 0 when empty.
    pub fn mean_us(&self) -> f64 {
        if self.count() == 0 {
            return 0.0;
        }
        self.histogram.mean()
    }

    /// Adds every value of `other` (used to merge per-thread histograms after a run).
    pub fn merge(&mut self, other: &LatencyHistogram) {
        // Both histograms share the same bounds, so addition cannot fail.
        let _ = self.histogram.add(&other.histogram);
        self.saturated += other.saturated;
    }

    /// Forgets every value, keeping the allocation.
    pub fn reset(&mut self) {
        self.histogram.reset();
        self.saturated = 0;
    }

    /// Writes the distribution in HdrHistogram's percentile-distribution text format (`.hgrm`,
    /// as `outputPercentileDistribution` prints it, values in µs, 5 ticks per half distance), which
    /// the HdrHistogram plotter reads.
    pub fn write_hgrm(&self, out: &mut impl io::Write) -> io::Result<()> {
        let mut text = String::new();
        let _ = writeln!(
            text,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        );
        let mut cumulative = 0u64;
        if self.count() > 0 {
            for v in self.histogram.iter_quantiles(5) {
                cumulative += v.count_since_last_iteration();
                let q = v.quantile_iterated_to();
                let inverse = if q < 1.0 {
                    format!("{:>14.2}", 1.0 / (1.0 - q))
                } else {
                    String::new()
                };
                let _ = writeln!(
                    text,
                    "{:>12.3} {:>2.12} {:>10} {}",
                    v.value_iterated_to() as f64,
                    q,
                    cumulative,
                    inverse
                );
            }
        }
        let _ = writeln!(
            text,
            "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
            self.mean_us(),
            if self.count() > 0 {
                self.histogram.stdev()
            } else {
                0.0
            }
        );
        let _ = writeln!(
            text,
            "#[Max     = {:>12.3}, Total count    = {:>12}]",
            self.max_us() as f64,
            self.count()
        );
        let _ = writeln!(
            text,
            "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
            self.histogram.buckets(),
            self.histogram.distinct_values()
        );
        out.write_all(text.as_bytes())
    }

    /// One Markdown table row: name, count, p50, p99, p99.9, max (µs).
    pub fn summary_row(&self) -> String {
        format!(
            "| {} | {} | {} | {} | {} | {} |",
            self.name,
            self.count(),
            self.quantile_us(0.5),
            self.quantile_us(0.99),
            self.quantile_us(0.999),
            self.max_us()
        )
    }

    /// The header that goes above [`LatencyHistogram::summary_row`] rows.
    pub fn summary_header() -> &'static str {
        "| path | samples | p50 µs | p99 µs | p99.9 µs | max µs |\n|---|---:|---:|---:|---:|---:|"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_follow_recorded_values() {
        let mut h = LatencyHistogram::new("window_close_to_ack");
        assert_eq!(h.quantile_us(0.5), 0);
        for v in 1..=1000u64 {
            h.record_us(v);
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.quantile_us(0.5), 500);
        assert_eq!(h.quantile_us(0.99), 990);
        assert_eq!(h.max_us(), 1000);
        assert!((h.mean_us() - 500.5).abs() < 1.0);
    }

    #[test]
    fn saturation_is_counted_not_lost() {
        let mut h = LatencyHistogram::new("x");
        h.record_us(0);
        h.record_us(MAX_TRACKED_US * 10);
        assert_eq!(h.count(), 2);
        assert_eq!(h.saturated(), 1);
        assert!(h.max_us() >= MAX_TRACKED_US);
        let mut other = LatencyHistogram::new("y");
        other.record_us(7);
        h.merge(&other);
        assert_eq!(h.count(), 3);
        h.reset();
        assert_eq!((h.count(), h.saturated()), (0, 0));
    }

    #[test]
    fn hgrm_lists_cumulative_counts_and_footer() {
        let mut h = LatencyHistogram::new("x");
        for v in [10u64, 20, 30, 40] {
            h.record_us(v);
        }
        let mut out = Vec::new();
        h.write_hgrm(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("       Value     Percentile"), "{text}");
        assert!(
            text.contains("#[Max     =       40.000, Total count    =            4]"),
            "{text}"
        );
        let last_data = text
            .lines()
            .rfind(|l| !l.starts_with('#') && !l.trim().is_empty())
            .unwrap();
        assert!(last_data.contains(" 4"), "{last_data}");
        assert!(h.summary_row().starts_with("| x | 4 |"));
    }
}
