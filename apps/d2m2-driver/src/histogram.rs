//! A fixed-size histogram of durations in whole microseconds: allocated
//! once, before the real-time loop; recording never allocates.

/// 1 µs bins over `[0, bins)` µs, an overflow count above, and the exact
/// largest value.
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Vec<u64>,
    overflow: u64,
    count: u64,
    max_us: f64,
}

/// A summary of a histogram, µs. All 0 when nothing was recorded.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Summary {
    /// Median (the upper edge of its 1 µs bin), µs.
    pub p50: f64,
    /// 99th percentile (upper bin edge), µs.
    pub p99: f64,
    /// The largest value, µs (exact).
    pub max: f64,
}

impl Histogram {
    /// 20 ms of 1 µs bins: every period and latency a sound loop has.
    pub const DEFAULT_BINS: usize = 20_000;

    /// An empty histogram of `bins` 1 µs bins (at least one).
    pub fn new(bins: usize) -> Self {
        Self {
            bins: vec![0; bins.max(1)],
            overflow: 0,
            count: 0,
            max_us: 0.0,
        }
    }

    /// Records one duration, µs (negative or NaN counts as 0).
    pub fn record_us(&mut self, us: f64) {
        let us = if us.is_nan() { 0.0 } else { us.max(0.0) };
        self.count += 1;
        if us > self.max_us {
            self.max_us = us;
        }
        // Bin k holds (k, k + 1] µs, bin 0 also holds exactly 0.
        let k = us.ceil() as usize;
        let k = k.saturating_sub(1);
        match self.bins.get_mut(k) {
            Some(b) => *b += 1,
            None => self.overflow += 1,
        }
    }

    /// Records a [`std::time::Duration`].
    pub fn record(&mut self, d: std::time::Duration) {
        self.record_us(d.as_secs_f64() * 1e6);
    }

    /// Values recorded.
    #[cfg(test)]
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (`q` in [0, 1]), µs: the upper edge of the bin that
    /// holds the ⌈q·count⌉-th smallest value, never above the maximum;
    /// the maximum if that value overflowed; 0 when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let q = if q.is_nan() { 1.0 } else { q.clamp(0.0, 1.0) };
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (k, &c) in self.bins.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return ((k + 1) as f64).min(self.max_us);
            }
        }
        self.max_us
    }

    /// p50, p99 and max.
    pub fn summary(&self) -> Summary {
        Summary {
            p50: self.quantile_us(0.5),
            p99: self.quantile_us(0.99),
            max: self.max_us,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_is_all_zero() {
        let h = Histogram::new(100);
        assert_eq!(h.summary(), Summary::default());
        assert_eq!(h.count(), 0);
    }

    #[test]
    fn percentiles_of_one_to_a_hundred() {
        let mut h = Histogram::new(1000);
        for v in 1..=100 {
            h.record_us(v as f64);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile_us(0.5), 50.0);
        assert_eq!(h.quantile_us(0.99), 99.0);
        assert_eq!(h.quantile_us(1.0), 100.0);
        assert_eq!(h.quantile_us(0.0), 1.0);
        assert_eq!(h.summary().max, 100.0);
    }

    #[test]
    fn fractions_round_up_to_their_bin_edge_but_not_past_the_max() {
        let mut h = Histogram::new(1000);
        for _ in 0..99 {
            h.record_us(699.2);
        }
        h.record_us(1234.5); // overflow of a 1000-bin histogram
        let s = h.summary();
        assert_eq!(s.p50, 700.0);
        assert_eq!(s.p99, 700.0);
        assert_eq!(s.max, 1234.5);
        // The overflowed value is the 100th: its quantile is the max.
        assert_eq!(h.quantile_us(1.0), 1234.5);
        let mut one = Histogram::new(10);
        one.record_us(0.3);
        assert_eq!(one.summary().p50, 0.3);
    }

    #[test]
    fn a_long_tail_shows_in_p99_only() {
        let mut h = Histogram::new(Histogram::DEFAULT_BINS);
        for i in 0..10_000 {
            h.record_us(if i % 100 == 0 { 1500.0 } else { 700.0 });
        }
        let s = h.summary();
        assert_eq!((s.p50, s.p99, s.max), (700.0, 700.0, 1500.0));
        h.record_us(1500.0);
        h.record_us(1500.0);
        assert_eq!(h.quantile_us(0.99), 1500.0);
        // Bad values count as 0 and never panic.
        h.record_us(f64::NAN);
        h.record_us(-5.0);
        assert_eq!(h.quantile_us(0.0), 1.0); // bin (0, 1] µs
        h.record(std::time::Duration::from_secs(3600));
        assert_eq!(h.summary().max, 3.6e9);
    }
}
