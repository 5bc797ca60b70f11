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
//! covariance from the residuals themselves, correlation included. `k` is the Bartlett
//! (triangle) kernel in pair start time with a bandwidth of twice the longest pair span, so
//! pairs that overlap weigh in fully correlated and pairs a span apart (sharing only an end
//! pose) at one half; the triangle kernel keeps `M` positive semi-definite for any pair times.

use crate::params::Kernel;
use crate::residual::{residual_and_jacobian, PairData, XData};
use lidarcal_core::{Mat6, Pose, Vec6};

/// The HAC "meat" `M` over `pairs` (sorted by start time or not) with the weights `w` at `x`.
pub fn hac_meat(pairs: &[&PairData], weights: &[Mat6], x: &Pose, kernel: Kernel) -> Mat6 {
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
    let bandwidth = 2.0 * span;
    let mut meat = Mat6::zeros();
    for (i, (ti, si)) in scored.iter().enumerate() {
        meat += si * si.transpose();
        for (tj, sj) in &scored[i + 1..] {
            let lag = tj - ti;
            if !(lag < bandwidth) {
                break;
            }
            let c = si * sj.transpose() * (1.0 - lag / bandwidth);
            meat += c + c.transpose();
        }
    }
    meat
}

/// The smallest covariance (in the metric of `model`) that is at least both `model` and
/// `empirical`: in coordinates where `model` is the identity, `empirical`'s eigenvalues below
/// one are raised to one. Used so that the correlation-aware covariance never reports less
/// than the noise model does. Also returns the largest standard-deviation ratio of the two
/// (1 when the model is never exceeded).
pub fn at_least(model: &Mat6, empirical: &Mat6) -> (Mat6, f64) {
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
    let raised = nalgebra::DVector::from_fn(n, |k, _| w.eigenvalues[k].max(1.0));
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
    fn at_least_is_above_both_and_equal_to_the_larger_when_they_commute() {
        let model = Mat6::from_diagonal(&Vec6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        let empirical = Mat6::from_diagonal(&Vec6::new(2.0, 1.0, 3.0, 8.0, 1.0, 7.0));
        let (m, ratio) = at_least(&model, &empirical);
        assert!((ratio - 2f64.sqrt()).abs() < 1e-9, "{ratio}");
        let expect = Mat6::from_diagonal(&Vec6::new(2.0, 2.0, 3.0, 8.0, 5.0, 7.0));
        assert!((m - expect).norm() < 1e-9, "{m}");
        // A correlated empirical covariance: the result dominates both (PSD differences).
        let a = Mat6::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 - 2.0);
        let empirical = a * a.transpose() * 0.5;
        let (m, _) = at_least(&model, &empirical);
        for d in [m - model, m - empirical] {
            assert!(d.symmetric_eigen().eigenvalues.min() > -1e-9);
        }
    }
}
