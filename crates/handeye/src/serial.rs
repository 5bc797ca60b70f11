//! The estimate's covariance when the pairs' errors are correlated in time.
//!
//! The maximum-likelihood covariance `H^-1` (`H = sum J_i^T W_i J_i`) treats every pair as an
//! independent measurement. Pairs that overlap in time are not: sliding pairs spanning `S`
//! seconds with one starting at every pose share most of their motion with their neighbours,
//! and odometry error drifts slowly, so neighbouring residuals move together. `H^-1` then
//! understates the error by about the square root of the number of pairs per span (measured on
//! the simulated tunnel: stated +-0.014 deg against errors of 0.06-0.08 deg, 4-5 sigma).
//!
//! The heteroskedasticity-and-autocorrelation-consistent (HAC, Newey-West) sandwich
//! `H^-1 M H^-1` with `M = sum_ij k(t_i - t_j) s_i s_j^T`, `s_i = J_i^T W_i r_i`, estimates the
//! covariance from the residuals themselves, correlation included. `k` (in pair start time) is
//! flat at 1 while two pairs overlap and falls linearly to 0 at twice the longest pair span
//! (a trapezoid): overlapping pairs share motion, so their errors are correlated by that share
//! (a triangle over the span on a random walk) and the flat top takes all of it, where the
//! Bartlett triangle over twice the span, used before, took 0.83 of it. The trapezoid is not
//! positive semi-definite for every input; [`at_least`] keeps the result above the noise
//! model's covariance whatever `M` is. With the demeaning correction and the median floor of
//! [`at_least`], the 6-D NEES of 3 s pairs on 100 s random walks (14 seeds, 4 motions) went
//! from 8.7-10.2 to 5.2-6.2; of consecutive pairs it stays 5-7.

use crate::params::Kernel;
use crate::residual::{residual_and_jacobian, PairData, XData};
use lidarcal_core::{Mat6, Pose, Vec6};

/// The HAC "meat" `M`, and whether the pairs' errors are alike in every direction.
#[derive(Clone, Copy, Debug)]
pub struct Meat {
    /// `sum_ij k(t_i - t_j) s_i s_j^T`, demeaning-corrected.
    pub m: Mat6,
    /// Whether the pairs' errors are alike in every direction (see [`alike`]).
    pub alike: bool,
    /// About how many independent stretches the recording holds for the sandwich: its length
    /// over twice the longest pair span (infinite for fewer than two pairs).
    pub stretches: f64,
}

impl Meat {
    /// What the sandwich is scaled by for the few stretches it is estimated from: with `K`
    /// of them a variance so estimated is about `chi^2_K / K` times the truth, and an error
    /// over its square root follows Student's t with `K` degrees of freedom, whose variance
    /// is `K / (K - 2)`; scaled so, the stated covariance is right on average (NEES at its
    /// dimension) instead of low by that factor. 1 for consecutive pairs over a recording
    /// (hundreds of stretches), 1.22 for 3 s pairs over 67 s (measured there: a drone's pitch
    /// 4.1 stated sigma off on one seed of 20), 2 below four stretches.
    pub fn small_sample_factor(&self) -> f64 {
        let k = self.stretches;
        if !k.is_finite() {
            1.0
        } else if k > 4.0 {
            k / (k - 2.0)
        } else {
            2.0
        }
    }
}

/// Whether overlapping pairs' errors are correlated alike in every direction: no pair carries
/// a map-anchored drift beside its end poses' jitter.
pub fn alike(pairs: &[&PairData]) -> bool {
    pairs
        .iter()
        .all(|p| p.drift_a.is_none() && p.drift_b.is_none())
}

/// The HAC meat over `pairs` (sorted by start time or not) with the weights `w` at `x`.
pub fn hac_meat(pairs: &[&PairData], weights: &[Mat6], x: &Pose, kernel: Kernel) -> Meat {
    let xd = XData::new(x);
    let mut scored: Vec<(f64, Vec6)> = pairs
        .iter()
        .zip(weights)
        .map(|(p, w)| {
            let (r, j) = residual_and_jacobian(p, &xd);
            let wr = w * r;
            let k = kernel.weight(wr.dot(&r));
            (p.t0_s, j.transpose() * wr * k)
        })
        .collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let span = pairs.iter().map(|p| p.t1_s - p.t0_s).fold(0.0, f64::max);
    let weight = |lag: f64| lag_weight(lag, span);
    let mut meat = Mat6::zeros();
    for (i, (ti, si)) in scored.iter().enumerate() {
        meat += si * si.transpose();
        for (tj, sj) in &scored[i + 1..] {
            let lag = tj - ti;
            if !(lag < 2.0 * span) {
                break;
            }
            let c = si * sj.transpose() * weight(lag);
            meat += c + c.transpose();
        }
    }
    // At the estimate the scores sum to zero, which takes from `M` about the kernel's width
    // over the recording's length (fixed-bandwidth asymptotics): given back, up to a half.
    let length = match (scored.first(), scored.last()) {
        (Some(first), Some(last)) => last.0 - first.0,
        _ => 0.0,
    };
    if scored.len() > 1 {
        let kept = 1.0 - 3.0 * span / length.max(1e-9);
        meat /= kept.max(0.5);
    }
    let stretches = if scored.len() > 1 {
        length / (2.0 * span.max(1e-12))
    } else {
        f64::INFINITY
    };
    Meat {
        m: meat,
        alike: alike(pairs),
        stretches,
    }
}

/// The HAC kernel at `lag` for pairs spanning at most `span`: 1 while two pairs overlap (the
/// motion they share makes their errors move together as much as that share, which a
/// Bartlett triangle over twice the span would give only 0.83 of on a random walk), then a
/// triangle down to 0 at twice the span (a slow drift shared across pairs).
fn lag_weight(lag: f64, span: f64) -> f64 {
    if lag <= span {
        1.0
    } else {
        ((2.0 * span - lag) / span.max(1e-12)).max(0.0)
    }
}

/// The smallest covariance (in the metric of `model`) that is at least both `model` and
/// `empirical`: in coordinates where `model` is the identity, `empirical`'s eigenvalues below
/// one are raised to one, and with `pool` those below their median to the median. Used so
/// that the correlation-aware covariance never reports less than the noise model does. Also returns the largest standard-deviation ratio of the two
/// (1 when the model is never exceeded).
pub fn at_least(model: &Mat6, empirical: &Mat6, pool: bool) -> (Mat6, f64) {
    let eig = model.symmetric_eigen();
    let scale = eig.eigenvalues.max().max(1e-300);
    // Square root of the model on its support; directions it does not span keep the model.
    let keep: Vec<usize> = (0..6)
        .filter(|&k| eig.eigenvalues[k] > 1e-14 * scale)
        .collect();
    if keep.is_empty() {
        return (*model, 1.0);
    }
    let n = keep.len();
    let basis = nalgebra::DMatrix::from_fn(6, n, |r, c| eig.eigenvectors[(r, keep[c])]);
    let sqrt = nalgebra::DVector::from_fn(n, |k, _| eig.eigenvalues[keep[k]].sqrt());
    // whitened = L^-1 E L^-T with L = basis * diag(sqrt)
    let e = nalgebra::DMatrix::from_column_slice(6, 6, empirical.as_slice());
    let mut whitened = basis.transpose() * e * &basis;
    for r in 0..n {
        for c in 0..n {
            whitened[(r, c)] /= sqrt[r] * sqrt[c];
        }
    }
    let w = nalgebra::SymmetricEigen::new(whitened);
    // Each direction's ratio is estimated from the few independent stretches the recording
    // holds (a third of its length over the pair span). With `pool` (a noise model alike in every direction, whose overlapping
    // pairs' errors are correlated alike: a random walk, or no correlation), a ratio below
    // the median is more likely noise than a direction the correlation spares, so every
    // direction is raised to at least the median ratio (the median, not the mean: one
    // direction's large ratio does not raise the others). On 3 s pairs of 100 s random walks,
    // the 6-D NEES went from 8.7-10.2 (per-direction ratios) to 5.2-6.2. Without it (a
    // map-anchored odometry's end-pose jitter, independent between pairs, beside its drift,
    // shared by overlapping pairs) the ratios differ by direction for real, 1 to 100.
    let mut sorted: Vec<f64> = w.eigenvalues.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    let median = 0.5 * (sorted[(n - 1) / 2] + sorted[n / 2]);
    let floor = if pool { median.max(1.0) } else { 1.0 };
    let raised = nalgebra::DVector::from_fn(n, |k, _| w.eigenvalues[k].max(floor));
    let ratio = raised.max().sqrt();
    let mut inner =
        &w.eigenvectors * nalgebra::DMatrix::from_diagonal(&raised) * w.eigenvectors.transpose();
    for r in 0..n {
        for c in 0..n {
            inner[(r, c)] *= sqrt[r] * sqrt[c];
        }
    }
    let out = &basis * inner * basis.transpose();
    (
        Mat6::from_fn(|r, c| 0.5 * (out[(r, c)] + out[(c, r)])),
        ratio,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_least_is_above_both_and_the_pooled_floor_when_they_commute() {
        let model = Mat6::from_diagonal(&Vec6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        let empirical = Mat6::from_diagonal(&Vec6::new(2.0, 1.0, 3.0, 8.0, 1.0, 7.0));
        let (m, ratio) = at_least(&model, &empirical, true);
        assert!((ratio - 2f64.sqrt()).abs() < 1e-9, "{ratio}");
        // Whitened ratios 2, 1/2, 1, 2, 1/5, 7/6: their median (1 + 7/6) / 2 is the floor.
        let mean = (1.0 + 7.0 / 6.0) / 2.0;
        let expect = Mat6::from_diagonal(&Vec6::new(
            2.0,
            2.0 * mean,
            3.0 * mean,
            8.0,
            5.0 * mean,
            7.0,
        ));
        assert!((m - expect).norm() < 1e-9, "{m}");
        // A correlated empirical covariance: the result dominates both (PSD differences).
        let a = Mat6::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 - 2.0);
        let empirical = a * a.transpose() * 0.5;
        let (m, _) = at_least(&model, &empirical, true);
        for d in [m - model, m - empirical] {
            assert!(d.symmetric_eigen().eigenvalues.min() > -1e-9);
        }
    }

    #[test]
    fn few_stretches_scale_the_sandwich_by_students_variance() {
        let meat = |stretches| Meat {
            m: Mat6::identity(),
            alike: true,
            stretches,
        };
        assert_eq!(meat(f64::INFINITY).small_sample_factor(), 1.0);
        assert!((meat(12.0).small_sample_factor() - 1.2).abs() < 1e-12);
        assert!((meat(1000.0).small_sample_factor() - 1.002).abs() < 1e-5);
        assert_eq!(meat(3.0).small_sample_factor(), 2.0);
    }
}
