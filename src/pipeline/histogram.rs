//! Durations in microseconds, for percentiles without storing samples or allocating per frame:
//! an HDR histogram (hdrhistogram, 3 significant digits, 1 µs to 1 h). Every percentile the
//! program prints (live latency, `solve` and `simulate` step times) comes from here, so they
//! all mean the same thing: the smallest recorded value that at least the fraction p of samples
//! does not exceed.

use hdrhistogram::Histogram as Hdr;

/// The largest duration kept exactly to 3 digits: one hour, in µs (longer ones are clamped).
const HIGHEST_US: u64 = 3_600_000_000;

/// Durations in microseconds.
#[derive(Clone)]
pub struct Histogram {
    hdr: Hdr<u64>,
    sum_us: f64,
    max_us: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            hdr: Hdr::new_with_bounds(1, HIGHEST_US, 3).expect("valid HDR bounds"),
            sum_us: 0.0,
            max_us: 0.0,
        }
    }
}

impl Histogram {
    /// Records one duration; NaN and negative durations are ignored.
    pub fn record(&mut self, us: f64) {
        if !us.is_finite() || us < 0.0 {
            return;
        }
        self.hdr
            .saturating_record((us.ceil() as u64).clamp(1, HIGHEST_US));
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
    }

    pub fn count(&self) -> u64 {
        self.hdr.len()
    }

    pub fn mean(&self) -> f64 {
        if self.count() == 0 {
            0.0
        } else {
            self.sum_us / self.count() as f64
        }
    }

    /// The exact largest duration recorded.
    pub fn max(&self) -> f64 {
        self.max_us
    }

    /// The `p`-quantile (0..=1) in µs (rounded up to whole µs, 3 significant digits); the exact
    /// maximum at 1; 0 when empty.
    pub fn quantile(&self, p: f64) -> f64 {
        if self.count() == 0 {
            return 0.0;
        }
        if p >= 1.0 {
            return self.max_us;
        }
        (self.hdr.value_at_quantile(p.max(0.0)) as f64).min(self.max_us.ceil())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = Histogram::default();
        for us in 0..1000 {
            h.record(us as f64 + 0.5);
        }
        h.record(250_000.0);
        assert_eq!(h.count(), 1001);
        // 1001 samples: the 501st smallest is 500.5 µs (recorded as 501), the 991st 990.5.
        assert_eq!(h.quantile(0.5), 501.0);
        assert_eq!(h.quantile(0.99), 991.0);
        assert_eq!(h.quantile(1.0), 250_000.0);
        assert_eq!(h.max(), 250_000.0);
        h.record(f64::NAN);
        h.record(-3.0);
        assert_eq!(h.count(), 1001);
    }

    #[test]
    fn long_durations_keep_three_digits() {
        let mut h = Histogram::default();
        for _ in 0..99 {
            h.record(12_345.0);
        }
        h.record(7_200_000_000.0); // two hours: clamped in the histogram, exact as the maximum
        let p50 = h.quantile(0.5);
        assert!((p50 - 12_345.0).abs() / 12_345.0 < 1e-3, "{p50}");
        assert_eq!(h.max(), 7_200_000_000.0);
    }

    #[test]
    fn empty_is_zero() {
        assert_eq!(Histogram::default().quantile(0.99), 0.0);
    }
}
