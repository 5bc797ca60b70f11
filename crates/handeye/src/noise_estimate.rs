//! The one estimate of the noise model from the residuals at an estimate: isotropic levels
//! when no covariances were given, else the variance factor (robustly, for a first estimate
//! with outliers still present) or the full variance components of the given covariances.

use crate::components::estimate_given_components;
use crate::mle::mahalanobis_sq;
use crate::noise::{estimate_isotropic, estimate_variance_factor, weights, NoiseModel};
use crate::residual::{residual, PairData, XData};

/// How the noise model is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NoiseEstimate {
    /// With outliers still present: medians (isotropic levels, or the variance factor alone).
    Robust,
    /// On inliers: means (isotropic), or the variance components started from this variance
    /// factor (given covariances).
    Components(f64),
    /// On inliers: the mean variance factor first, then the variance components from it.
    ComponentsFromMean,
}

/// Squared Mahalanobis residuals of `pairs` at `x` under the given covariances as they are
/// (variance factor 1).
fn unit_chi2(pairs: &[&PairData], x: &XData) -> Vec<f64> {
    let unit = weights(pairs, x, &NoiseModel::given(1.0));
    pairs
        .iter()
        .zip(&unit)
        .map(|(p, w)| mahalanobis_sq(&residual(p, x), w))
        .collect()
}

/// The noise model of `pairs` at `x`; `given` says whether every pair carries usable
/// covariances.
pub fn estimate_noise(
    pairs: &[&PairData],
    x: &XData,
    given: bool,
    how: NoiseEstimate,
) -> NoiseModel {
    let all: Vec<usize> = (0..pairs.len()).collect();
    if !given {
        return estimate_isotropic(pairs, &all, x, how == NoiseEstimate::Robust);
    }
    match how {
        NoiseEstimate::Robust => {
            NoiseModel::given(estimate_variance_factor(&unit_chi2(pairs, x), true))
        }
        NoiseEstimate::Components(start) => estimate_given_components(pairs, &all, x, start),
        NoiseEstimate::ComponentsFromMean => {
            let factor = estimate_variance_factor(&unit_chi2(pairs, x), false);
            estimate_given_components(pairs, &all, x, factor)
        }
    }
}
