//! Latency and delay histograms (HdrHistogram, 3 significant digits), their summaries in reports,
//! and the percentile-distribution text that HdrHistogram's tools read.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Highest value a histogram holds: 60 s in nanoseconds. Larger values are clamped and counted.
const HIGHEST_NS: u64 = 60_000_000_000;

/// A histogram of non-negative integer values (nanoseconds, of wall or of model time).
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    histogram: Histogram<u64>,
    clamped: u64,
    negative: u64,
}

/// The figures a report keeps of a histogram, in the histogram's unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// 99.99th percentile.
    pub p9999: u64,
    /// Largest value.
    pub max: u64,
    /// Smallest value.
    pub min: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram from 1 to 60e9 with 3 significant digits.
    pub fn new() -> Self {
        Self {
            // The bounds are constants that HdrHistogram accepts, so this cannot fail.
            histogram: Histogram::new_with_bounds(1, HIGHEST_NS, 3)
                .unwrap_or_else(|_| unreachable!("constant histogram bounds are valid")),
            clamped: 0,
            negative: 0,
        }
    }

    /// Records a value; negative values are recorded as 0 and counted, values past the range are
    /// clamped and counted.
    pub fn record(&mut self, value: i64) {
        let v = if value < 0 {
            self.negative += 1;
            0
        } else {
            value as u64
        };
        let v = if v > HIGHEST_NS {
            self.clamped += 1;
            HIGHEST_NS
        } else {
            v
        };
        self.histogram.saturating_record(v);
    }

    /// Adds every value `other` recorded (both have the same bounds, so none is lost).
    pub fn merge(&mut self, other: &LatencyHistogram) {
        // Same bounds and precision on both sides: `add` cannot fail.
        let _ = self.histogram.add(&other.histogram);
        self.clamped += other.clamped;
        self.negative += other.negative;
    }

    /// Values recorded.
    pub fn len(&self) -> u64 {
        self.histogram.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.histogram.is_empty()
    }

    /// Values past the range (recorded as the highest).
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    /// Values that were negative (recorded as 0).
    pub fn negative(&self) -> u64 {
        self.negative
    }

    /// The report figures.
    pub fn summary(&self) -> LatencySummary {
        let h = &self.histogram;
        LatencySummary {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            p9999: h.value_at_quantile(0.9999),
            max: h.max(),
            min: h.min(),
        }
    }

    /// HdrHistogram's percentile distribution text (the `.hgrm` format of
    /// `outputPercentileDistribution`), values divided by `scale` (1000 gives microseconds).
    pub fn percentile_distribution(&self, scale: f64) -> String {
        let h = &self.histogram;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        );
        for v in h.iter_quantiles(5) {
            let q = v.quantile_iterated_to();
            let inverse = if q < 1.0 {
                format!("{:>14.2}", 1.0 / (1.0 - q))
            } else {
                String::new()
            };
            let _ = writeln!(
                out,
                "{:>12.3} {:>14.12} {:>10} {}",
                v.value_iterated_to() as f64 / scale,
                q,
                v.count_since_last_iteration(),
                inverse
            );
        }
        let mean = h.mean() / scale;
        let stdev = h.stdev() / scale;
        let _ = writeln!(
            out,
            "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
            mean, stdev
        );
        let _ = writeln!(
            out,
            "#[Max     = {:>12.3}, Total count    = {:>12}]",
            h.max() as f64 / scale,
            h.len()
        );
        let _ = writeln!(
            out,
            "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
            h.buckets(),
            h.distinct_values()
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_reports_percentiles_within_three_digits() {
        let mut h = LatencyHistogram::new();
        for v in 1..=10_000 {
            h.record(v * 1000);
        }
        let s = h.summary();
        assert_eq!(s.count, 10_000);
        assert!((s.p50 as f64 / 5_000_000.0 - 1.0).abs() < 1e-3);
        assert!((s.p99 as f64 / 9_900_000.0 - 1.0).abs() < 1e-3);
        assert!((s.max as f64 / 10_000_000.0 - 1.0).abs() < 1e-3);
    }

    #[test]
    fn negative_and_huge_values_are_counted_not_lost() {
        let mut h = LatencyHistogram::new();
        h.record(-5);
        h.record(i64::MAX);
        assert_eq!(h.len(), 2);
        assert_eq!(h.negative(), 1);
        assert_eq!(h.clamped(), 1);
        assert_eq!(h.summary().min, 0);
        assert!(h.summary().max >= HIGHEST_NS - HIGHEST_NS / 500);
    }

    #[test]
    fn percentile_text_has_the_hgrm_shape() {
        let mut h = LatencyHistogram::new();
        for v in [1000, 2000, 3000, 50_000] {
            h.record(v);
        }
        let text = h.percentile_distribution(1000.0);
        assert!(text.starts_with("       Value     Percentile"));
        assert!(text.contains("#[Max     ="));
        assert!(text.contains("Total count    =            4"));
    }
}
