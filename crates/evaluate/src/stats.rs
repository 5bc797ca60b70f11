//! Each metric's uncertainty from its spread over windows: the bootstrap over windows
//! (Efron), so that two calibrations judged on the same windows are compared by the windows'
//! paired differences, with a confidence, not by two bare numbers.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// A metric over the windows: its mean and the bootstrap standard deviation of that mean.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean over the windows that gave a value.
    pub value: f64,
    /// Bootstrap standard deviation of the mean.
    pub std: f64,
    /// Windows that gave a value.
    pub windows: usize,
}

/// One candidate against another on the same windows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Mean over the windows of (candidate - other).
    pub difference: f64,
    /// Its bootstrap standard deviation.
    pub std: f64,
    /// Share of bootstrap resamples whose mean difference has the observed sign: how sure
    /// the comparison is of which is lower.
    pub confidence: f64,
    /// Windows whose own difference has that sign.
    pub windows_agree: usize,
    /// Windows where both gave a value.
    pub windows: usize,
}

/// Fewest windows a summary or comparison rests on.
const MIN_WINDOWS: usize = 3;

/// The seed of every bootstrap (a run's figures repeat).
const SEED: u64 = 0x1ee7;

/// Resampled means of `v`.
fn resampled_means(v: &[f64], resamples: usize) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
    (0..resamples)
        .map(|_| {
            (0..v.len())
                .map(|_| v[rng.gen_range(0..v.len())])
                .sum::<f64>()
                / v.len() as f64
        })
        .collect()
}

fn std_of(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt()
}

/// The mean of the windows' values and its bootstrap std (`None` under 3 windows).
pub fn summarize(values: &[Option<f64>], resamples: usize) -> Option<Summary> {
    let v: Vec<f64> = values.iter().flatten().copied().collect();
    if v.len() < MIN_WINDOWS {
        return None;
    }
    Some(Summary {
        value: v.iter().sum::<f64>() / v.len() as f64,
        std: std_of(&resampled_means(&v, resamples)),
        windows: v.len(),
    })
}

/// `candidate` against `other`, window by window (`None` under 3 shared windows).
pub fn compare(
    candidate: &[Option<f64>],
    other: &[Option<f64>],
    resamples: usize,
) -> Option<Comparison> {
    let d: Vec<f64> = candidate
        .iter()
        .zip(other)
        .filter_map(|(a, b)| Some((*a)? - (*b)?))
        .collect();
    if d.len() < MIN_WINDOWS {
        return None;
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let means = resampled_means(&d, resamples);
    let sign = mean.signum();
    let confidence = if mean == 0.0 {
        0.5
    } else {
        means.iter().filter(|m| m.signum() == sign).count() as f64 / means.len() as f64
    };
    Some(Comparison {
        difference: mean,
        std: std_of(&means),
        confidence,
        windows_agree: d
            .iter()
            .filter(|x| x.signum() == sign && **x != 0.0)
            .count(),
        windows: d.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_consistent_difference_is_confident_and_noise_is_not() {
        let a: Vec<Option<f64>> = (0..20)
            .map(|i| Some(1.0 + 0.1 * (i as f64).sin()))
            .collect();
        let b: Vec<Option<f64>> = a.iter().map(|v| v.map(|x| x + 0.05)).collect();
        let c = compare(&b, &a, 400).unwrap();
        assert!((c.difference - 0.05).abs() < 1e-12);
        assert_eq!((c.windows_agree, c.windows), (20, 20));
        assert!(c.confidence > 0.99);
        let noise: Vec<Option<f64>> = (0..20)
            .map(|i| Some(1.0 + if i % 2 == 0 { 0.01 } else { -0.01 }))
            .collect();
        let flat: Vec<Option<f64>> = vec![Some(1.0); 20];
        let c = compare(&noise, &flat, 400).unwrap();
        assert!(c.confidence < 0.9, "{c:?}");
        let s = summarize(&a, 400).unwrap();
        assert!(s.std > 0.0 && s.std < 0.05 && s.windows == 20);
        assert!(summarize(&[Some(1.0), None], 400).is_none());
    }
}
