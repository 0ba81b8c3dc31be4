//! Statistics in fixed memory, whatever the length of the run: a log-spaced histogram for
//! percentiles (loop lateness, solve times) and a decimating series for plots. Nothing here
//! grows with the number of ticks: a 10 h run keeps what a 10 s run keeps.

/// Bins per factor of 10: a percentile is reported within 0.5 % of the true sample.
const BINS_PER_DECADE: usize = 460;
/// Smallest value binned (below it, and zero or negative, goes to the first bin): 1 ns in
/// seconds, 1e-3 µs in microseconds.
const LOW: f64 = 1e-9;
/// Decades covered above `LOW` (1e-9 .. 1e6).
const DECADES: usize = 15;
const BINS: usize = BINS_PER_DECADE * DECADES + 2;

/// Percentiles of a stream of non-negative samples in fixed memory (≈ 55 KB): log-spaced
/// bins, 0.5 % relative resolution from 1e-9 to 1e6; the minimum and maximum are exact.
#[derive(Clone, Debug)]
pub struct Histogram {
    counts: Vec<u64>,
    n: u64,
    min: f64,
    max: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram::new()
    }
}

impl Histogram {
    /// Empty.
    pub fn new() -> Self {
        Histogram {
            counts: vec![0; BINS],
            n: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }

    fn bin(x: f64) -> usize {
        if x.is_nan() || x <= LOW {
            return 0;
        }
        let b = ((x / LOW).log10() * BINS_PER_DECADE as f64) as usize + 1;
        b.min(BINS - 1)
    }

    /// A representative value of bin `b` (its geometric middle).
    fn value(b: usize) -> f64 {
        if b == 0 {
            return 0.0;
        }
        LOW * 10f64.powf((b as f64 - 0.5) / BINS_PER_DECADE as f64)
    }

    /// Adds a sample (NaN is ignored).
    pub fn add(&mut self, x: f64) {
        if x.is_nan() {
            return;
        }
        self.counts[Self::bin(x)] += 1;
        self.n += 1;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    /// Samples added.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether no sample was added.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The largest sample (0 when empty).
    pub fn max(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.max
        }
    }

    /// The `p` quantile (0..=1) to 0.5 %, clamped to the exact extremes; 0 when empty.
    pub fn quantile(&self, p: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        // The sample of rank round((n − 1) p), as a sorted vector would give.
        let rank = ((self.n - 1) as f64 * p.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0;
        for (b, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                return Self::value(b).clamp(self.min, self.max);
            }
        }
        self.max
    }
}

/// A time series for plots in fixed memory: at most `2 · cap` points; when full, every
/// other point is dropped and the stride doubles, so the kept points stay evenly spaced in
/// time over the whole run.
#[derive(Clone, Debug)]
pub struct Decimated {
    cap: usize,
    stride: u64,
    seen: u64,
    /// Times of the kept points.
    pub t: Vec<f64>,
    /// One vector per channel, the kept values.
    pub values: Vec<Vec<f64>>,
}

impl Decimated {
    /// `channels` series keeping between `cap` and `2 · cap` points.
    pub fn new(channels: usize, cap: usize) -> Self {
        let cap = cap.max(2);
        Decimated {
            cap,
            stride: 1,
            seen: 0,
            t: Vec::with_capacity(2 * cap),
            values: vec![Vec::with_capacity(2 * cap); channels],
        }
    }

    /// Offers one sample (`v` has one value per channel).
    pub fn push(&mut self, t: f64, v: &[f64]) {
        // The stride is a power of two.
        let keep = self.seen & (self.stride - 1) == 0;
        self.seen += 1;
        if !keep {
            return;
        }
        self.t.push(t);
        for (s, x) in self.values.iter_mut().zip(v) {
            s.push(*x);
        }
        if self.t.len() >= 2 * self.cap {
            // In place: every other point kept, the buffer (sized once) reused, so that
            // halving allocates nothing and the memory stays what `new` reserved.
            let halve = |s: &mut Vec<f64>| {
                let kept = s.len().div_ceil(2);
                for i in 0..kept {
                    s[i] = s[2 * i];
                }
                s.truncate(kept);
            };
            halve(&mut self.t);
            for s in &mut self.values {
                halve(s);
            }
            self.stride *= 2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_half_a_percent_of_the_sorted_samples() {
        let mut h = Histogram::new();
        let mut v: Vec<f64> = (1..=100_000).map(|i| 1e-7 * (i as f64).powf(1.3)).collect();
        for x in &v {
            h.add(*x);
        }
        v.sort_by(f64::total_cmp);
        for p in [0.0, 0.01, 0.5, 0.9, 0.99, 0.999, 1.0] {
            let exact = v[((v.len() - 1) as f64 * p).round() as usize];
            let got = h.quantile(p);
            assert!(
                (got - exact).abs() <= 5e-3 * exact,
                "p{p}: {got} vs {exact}"
            );
        }
        assert_eq!(h.max(), *v.last().unwrap());
        assert_eq!(h.len(), 100_000);
        let mut z = Histogram::new();
        z.add(0.0);
        z.add(0.0);
        assert_eq!(z.quantile(0.5), 0.0);
        assert_eq!(Histogram::new().quantile(0.5), 0.0);
    }

    #[test]
    fn a_decimated_series_stays_bounded_and_evenly_spaced() {
        let mut d = Decimated::new(2, 1000);
        for k in 0..1_000_000u64 {
            let t = k as f64 * 1e-3;
            d.push(t, &[t, -t]);
        }
        assert!(
            d.t.len() >= 1000 && d.t.len() < 2000,
            "{} points",
            d.t.len()
        );
        let step = d.t[1] - d.t[0];
        for w in d.t.windows(2) {
            assert!((w[1] - w[0] - step).abs() < 1e-9);
        }
        assert_eq!(d.t[0], 0.0);
        assert!(*d.t.last().unwrap() > 999.0 - 2.0 * step);
        assert_eq!(d.values[1][5], -d.t[5]);
    }
}
