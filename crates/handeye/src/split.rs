//! A model check: does one rigid extrinsic explain the whole recording?
//!
//! The pairs are split at their median start time and each half is solved on its own (from the
//! estimate, on the directions the whole determines, the same noise model and kernel), with
//! its covariance as the whole's is made (noise model raised to the HAC sandwich). Under the
//! model (one extrinsic, the noise as modelled) the two halves differ within their summed
//! covariance; a difference beyond the chi-square 99.9% quantile says that something the model
//! does not hold changed between them: a mount that moved, clocks that drift apart, a
//! trajectory given in the wrong frames (b's poses inverted), one sensor's odometry drifting.
//! The estimate is then the average of two different things, and its stated uncertainty must
//! cover the difference: [`SplitCheck::widened`] adds it.

use crate::mle::{normal_equations, refine};
use crate::noise::{weights, NoiseModel};
use crate::params::{Kernel, LmParams};
use crate::residual::{PairData, XData};
use crate::serial::{at_least, hac_meat};
use lidarcal_core::{se3, Mat6, Pose, Vec6};
use nalgebra::DMatrix;

/// Fewer pairs than this in a half: no check.
const MIN_HALF: usize = 20;

/// Chi-square 99.9% quantiles for 1..6 degrees of freedom.
const CHI2_999: [f64; 6] = [10.83, 13.82, 16.27, 18.47, 20.52, 22.46];

/// The quantile is raised by this factor for independent pairs (real odometry errors have
/// heavier tails than Gaussian) ...
const MARGIN_INDEPENDENT: f64 = 1.5;
/// ... and for overlapping pairs, whose covariance (the HAC sandwich of each half) rests on a
/// few effective samples, so that the distance has far heavier tails than chi-square (Hotelling:
/// with 16 effective samples in 6 dimensions the 99.9% point is about 80). Measured on simulated
/// rigid cases with 3 s pairs at 10 Hz: up to 69, against 440-800 for a mount that turned by
/// 3 deg halfway (1,300-1,400 with consecutive pairs).
const MARGIN_OVERLAPPING: f64 = 4.0;

/// The two halves compared.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitCheck {
    /// `Log(first^-1 second)`: the second half's estimate as a right perturbation of the
    /// first's (x y z rx ry rz, in b's frame).
    pub difference: Vec6,
    /// Its Mahalanobis distance squared under the two halves' summed covariance.
    pub mahalanobis_sq: f64,
    /// What it is compared with: the chi-square 99.9% quantile of the directions the motion
    /// determines, with a margin (see [`MARGIN_INDEPENDENT`], [`MARGIN_OVERLAPPING`]).
    pub threshold: f64,
    /// Start of the second half [s].
    pub split_s: f64,
}

impl SplitCheck {
    /// The halves disagree beyond the model's noise.
    pub fn disagree(&self) -> bool {
        self.mahalanobis_sq > self.threshold
    }

    /// `covariance` raised by the halves' difference (the outer product of the difference: the
    /// whole's estimate lies between the two, within the difference of either).
    pub fn widened(&self, covariance: &Mat6) -> Mat6 {
        covariance + self.difference * self.difference.transpose()
    }
}

/// The halves' estimates and covariances, compared (see the module); `None` when a half is too
/// short or a solve fails.
pub fn split_check(
    used: &[&PairData],
    x: &Pose,
    model: &NoiseModel,
    basis: &DMatrix<f64>,
    kernel: Kernel,
    lm: &LmParams,
) -> Option<SplitCheck> {
    let k = basis.ncols();
    if k == 0 || used.len() < 2 * MIN_HALF {
        return None;
    }
    let mut starts: Vec<f64> = used.iter().map(|p| p.t0_s).collect();
    starts.sort_by(f64::total_cmp);
    let split_s = starts[starts.len() / 2];
    // A half keeps the pairs that start in it: pairs straddling the split are in the first.
    let (first, second): (Vec<&PairData>, Vec<&PairData>) =
        used.iter().copied().partition(|p| p.t0_s < split_s);
    if first.len() < MIN_HALF || second.len() < MIN_HALF {
        return None;
    }
    let (x1, c1) = half(&first, x, model, basis, kernel, lm)?;
    let (x2, c2) = half(&second, x, model, basis, kernel, lm)?;
    let difference = se3::log(&(x1.inverse() * x2));
    let p = basis;
    let d = DMatrix::from_column_slice(6, 1, difference.as_slice());
    let sum = DMatrix::from_column_slice(6, 6, (c1 + c2).as_slice());
    let reduced = p.transpose() * sum * p;
    let pd = p.transpose() * &d;
    let m = reduced.cholesky()?.solve(&pd);
    let mahalanobis_sq = (pd.transpose() * m)[(0, 0)];
    // Only the determined part of the difference counts.
    let determined = p * &pd;
    let overlapping = overlap(used);
    let threshold = if overlapping {
        CHI2_999[5] * MARGIN_OVERLAPPING
    } else {
        CHI2_999[k - 1] * MARGIN_INDEPENDENT
    };
    Some(SplitCheck {
        difference: Vec6::from_iterator(determined.iter().copied()),
        mahalanobis_sq,
        threshold,
        split_s,
    })
}

/// Whether the pairs overlap in time (a pair starts before the previous one ends), in the
/// median.
fn overlap(pairs: &[&PairData]) -> bool {
    let mut starts: Vec<f64> = pairs.iter().map(|p| p.t0_s).collect();
    starts.sort_by(f64::total_cmp);
    let mut gaps: Vec<f64> = starts.windows(2).map(|w| w[1] - w[0]).collect();
    let mut spans: Vec<f64> = pairs.iter().map(|p| p.t1_s - p.t0_s).collect();
    if gaps.is_empty() {
        return false;
    }
    gaps.sort_by(f64::total_cmp);
    spans.sort_by(f64::total_cmp);
    spans[spans.len() / 2] > 1.5 * gaps[gaps.len() / 2]
}

/// One half's estimate and covariance on `basis`.
fn half(
    pairs: &[&PairData],
    x: &Pose,
    model: &NoiseModel,
    basis: &DMatrix<f64>,
    kernel: Kernel,
    lm: &LmParams,
) -> Option<(Pose, Mat6)> {
    let w = weights(pairs, &XData::new(x), model);
    let out = refine(pairs, &w, x, basis, kernel, lm);
    let xh = out.a_from_b;
    let h = normal_equations(pairs, &w, &xh, kernel).0;
    let info = DMatrix::from_column_slice(6, 6, h.as_slice());
    let inv = (basis.transpose() * info * basis).cholesky()?.inverse();
    let full = basis * &inv * basis.transpose();
    let cov = Mat6::from_fn(|r, c| full[(r, c)]);
    let meat = hac_meat(pairs, &w, &xh, kernel);
    let m = DMatrix::from_column_slice(6, 6, meat.m.as_slice());
    let sandwich = basis * &inv * (basis.transpose() * m * basis) * &inv * basis.transpose();
    let (cov, _) = at_least(&cov, &Mat6::from_fn(|r, c| sandwich[(r, c)]), meat.alike);
    Some((xh, cov))
}
