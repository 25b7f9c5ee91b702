//! A fixed-size histogram of durations at 1 µs resolution (up to 100 ms, beyond that only the
//! maximum is exact), for latency percentiles without storing samples or allocating per frame.

const BUCKETS: usize = 100_000;

/// Durations in microseconds.
#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u32]>,
    overflow: u64,
    n: u64,
    sum_us: f64,
    max_us: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            counts: vec![0; BUCKETS].into_boxed_slice(),
            overflow: 0,
            n: 0,
            sum_us: 0.0,
            max_us: 0.0,
        }
    }
}

impl Histogram {
    pub fn record(&mut self, us: f64) {
        if !us.is_finite() || us < 0.0 {
            return;
        }
        let k = us as usize;
        match self.counts.get_mut(k) {
            Some(c) => *c = c.saturating_add(1),
            None => self.overflow += 1,
        }
        self.n += 1;
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
    }

    pub fn count(&self) -> u64 {
        self.n
    }

    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum_us / self.n as f64
        }
    }

    pub fn max(&self) -> f64 {
        self.max_us
    }

    /// The `p`-quantile (0..=1) in µs, rounded up to the bucket's upper edge; 0 when empty.
    pub fn quantile(&self, p: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((p.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += c as u64;
            if seen >= rank {
                return (k + 1) as f64;
            }
        }
        self.max_us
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
        assert_eq!(h.quantile(0.5), 501.0);
        assert_eq!(h.quantile(0.99), 991.0);
        assert_eq!(h.quantile(1.0), 250_000.0);
        assert_eq!(h.max(), 250_000.0);
        h.record(f64::NAN);
        assert_eq!(h.count(), 1001);
    }

    #[test]
    fn empty_is_zero() {
        assert_eq!(Histogram::default().quantile(0.99), 0.0);
    }
}
