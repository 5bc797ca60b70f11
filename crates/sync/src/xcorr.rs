//! Normalised cross-correlation of two sampled signals with gaps, at every lag at once.
//!
//! Each signal is a regular grid of values with a mask (1 where a value is present). For a lag
//! `k`, the correlation is Pearson's over the samples present in both, `x[j]` against
//! `y[j + k]`; its six sums (count, sums, sums of squares, cross sum) are each a
//! cross-correlation of masked series, computed for all lags by FFT (rustfft), so that a search
//! over a whole hour-long recording costs `O(n log n)` rather than `O(n^2)`.

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// A signal on a regular grid: `values[j]` at `t0 + j * step`, present where `mask[j]`.
#[derive(Clone, Debug)]
pub struct Gridded {
    /// Time of the first sample [s].
    pub t0_s: f64,
    /// Values (0 where absent).
    pub values: Vec<f64>,
    /// Presence.
    pub mask: Vec<bool>,
}

impl Gridded {
    /// Number of present samples.
    pub fn present(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }
}

/// The correlation at one lag.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LagScore {
    /// `y`'s index minus `x`'s: sample `j` of `x` lines up with sample `j + lag` of `y`.
    pub lag: i64,
    /// Pearson correlation over the overlap.
    pub correlation: f64,
    /// Samples present in both.
    pub overlap: usize,
}

/// `c[k] = sum_j u[j] v[j + k]` for `k` in `-(n_u - 1) ..= n_v - 1`, indexed by `k + n_u - 1`.
struct Correlator {
    n_u: usize,
    size: usize,
    forward: std::sync::Arc<dyn rustfft::Fft<f64>>,
    inverse: std::sync::Arc<dyn rustfft::Fft<f64>>,
}

impl Correlator {
    fn new(n_u: usize, n_v: usize) -> Self {
        let size = (n_u + n_v).next_power_of_two();
        let mut planner = FftPlanner::new();
        Self {
            n_u,
            size,
            forward: planner.plan_fft_forward(size),
            inverse: planner.plan_fft_inverse(size),
        }
    }

    fn spectrum(&self, s: &[f64]) -> Vec<Complex<f64>> {
        let mut buf: Vec<Complex<f64>> = s.iter().map(|&v| Complex::new(v, 0.0)).collect();
        buf.resize(self.size, Complex::new(0.0, 0.0));
        self.forward.process(&mut buf);
        buf
    }

    /// The correlation of two spectra, all lags, as real values.
    fn correlate(&self, u: &[Complex<f64>], v: &[Complex<f64>], n_v: usize) -> Vec<f64> {
        let mut prod: Vec<Complex<f64>> = u.iter().zip(v).map(|(a, b)| a.conj() * b).collect();
        self.inverse.process(&mut prod);
        let scale = 1.0 / self.size as f64;
        // Lag k sits at index k mod size.
        (-(self.n_u as i64 - 1)..=(n_v as i64 - 1))
            .map(|k| prod[k.rem_euclid(self.size as i64) as usize].re * scale)
            .collect()
    }
}

/// The correlation of `x` and `y` at every lag with at least `min_overlap` samples in common.
pub fn correlate_all(x: &Gridded, y: &Gridded, min_overlap: usize) -> Vec<LagScore> {
    let (n, m) = (x.values.len(), y.values.len());
    if n == 0 || m == 0 {
        return Vec::new();
    }
    let c = Correlator::new(n, m);
    let ind =
        |g: &Gridded| -> Vec<f64> { g.mask.iter().map(|&b| f64::from(u8::from(b))).collect() };
    let val = |g: &Gridded| -> Vec<f64> {
        g.values
            .iter()
            .zip(&g.mask)
            .map(|(&v, &b)| if b { v } else { 0.0 })
            .collect()
    };
    let sq = |v: &[f64]| -> Vec<f64> { v.iter().map(|a| a * a).collect() };
    let (mx, vx) = (ind(x), val(x));
    let (my, vy) = (ind(y), val(y));
    let (fmx, fvx, fsx) = (c.spectrum(&mx), c.spectrum(&vx), c.spectrum(&sq(&vx)));
    let (fmy, fvy, fsy) = (c.spectrum(&my), c.spectrum(&vy), c.spectrum(&sq(&vy)));
    let count = c.correlate(&fmx, &fmy, m);
    let sum_x = c.correlate(&fvx, &fmy, m);
    let sum_y = c.correlate(&fmx, &fvy, m);
    let sum_xx = c.correlate(&fsx, &fmy, m);
    let sum_yy = c.correlate(&fmx, &fsy, m);
    let sum_xy = c.correlate(&fvx, &fvy, m);
    // Relative rounding of the FFT sums: variances below this fraction of the raw second
    // moment are taken as zero (a constant signal over the overlap has no correlation).
    const ROUNDING: f64 = 1e-9;
    (0..count.len())
        .filter_map(|i| {
            let k = count[i].round();
            if k < min_overlap.max(2) as f64 {
                return None;
            }
            let vx = sum_xx[i] - sum_x[i] * sum_x[i] / k;
            let vy = sum_yy[i] - sum_y[i] * sum_y[i] / k;
            if vx <= ROUNDING * sum_xx[i].abs() || vy <= ROUNDING * sum_yy[i].abs() {
                return None;
            }
            let cov = sum_xy[i] - sum_x[i] * sum_y[i] / k;
            Some(LagScore {
                lag: i as i64 - (n as i64 - 1),
                correlation: (cov / (vx * vy).sqrt()).clamp(-1.0, 1.0),
                overlap: k as usize,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(values: Vec<f64>, mask: Vec<bool>) -> Gridded {
        Gridded {
            t0_s: 0.0,
            values,
            mask,
        }
    }

    /// Direct evaluation of one lag (the reference).
    fn direct(x: &Gridded, y: &Gridded, lag: i64) -> Option<(f64, usize)> {
        let v: Vec<(f64, f64)> = (0..x.values.len() as i64)
            .filter_map(|j| {
                let k = j + lag;
                (k >= 0
                    && (k as usize) < y.values.len()
                    && x.mask[j as usize]
                    && y.mask[k as usize])
                    .then(|| (x.values[j as usize], y.values[k as usize]))
            })
            .collect();
        let n = v.len() as f64;
        let (mx, my) = v
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
        for (a, b) in &v {
            sxy += (a - mx) * (b - my);
            sxx += (a - mx).powi(2);
            syy += (b - my).powi(2);
        }
        (v.len() >= 2 && sxx > 0.0 && syy > 0.0).then(|| (sxy / (sxx * syy).sqrt(), v.len()))
    }

    #[test]
    fn every_lag_equals_the_direct_sum_with_gaps() {
        let n = 300;
        let x = grid(
            (0..n)
                .map(|j| (j as f64 * 0.1).sin() + 0.3 * (j as f64 * 0.37).cos())
                .collect(),
            (0..n)
                .map(|j| j % 17 != 3 && !(100..120).contains(&j))
                .collect(),
        );
        let y = grid(
            (0..200)
                .map(|j| ((j + 40) as f64 * 0.1).sin() + 0.01 * (j as f64).cos())
                .collect(),
            (0..200).map(|j| j % 11 != 5).collect(),
        );
        let all = correlate_all(&x, &y, 10);
        assert!(!all.is_empty());
        for s in &all {
            let (c, k) = direct(&x, &y, s.lag).unwrap();
            assert_eq!(k, s.overlap, "lag {}", s.lag);
            assert!(
                (c - s.correlation).abs() < 1e-9,
                "lag {}: {c} vs {}",
                s.lag,
                s.correlation
            );
        }
        // y[j] follows x[j + 40]: over a long overlap the best lag is -40.
        let best = correlate_all(&x, &y, 150)
            .into_iter()
            .max_by(|a, b| a.correlation.total_cmp(&b.correlation))
            .unwrap();
        assert_eq!(best.lag, -40);
    }

    #[test]
    fn constant_or_empty_signals_have_no_correlation() {
        let x = grid(vec![1.0; 50], vec![true; 50]);
        let y = grid((0..50).map(|j| j as f64).collect(), vec![true; 50]);
        assert!(correlate_all(&x, &y, 5).is_empty());
        assert!(correlate_all(&grid(vec![], vec![]), &y, 5).is_empty());
    }
}
