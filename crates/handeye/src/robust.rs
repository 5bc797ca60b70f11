//! The robust refinement rounds of the maximum-likelihood solve: propagate covariances at the
//! current estimate, gate outliers with the predictive covariance, Levenberg-Marquardt with a
//! robust kernel, re-estimate the noise, until the inlier set is stable.

use crate::error::HandEyeError;
use crate::mle::{full_basis, mahalanobis_sq, refine};
use crate::noise::{weights, NoiseModel};
use crate::noise_estimate::{estimate_noise, NoiseEstimate};
use crate::params::HandEyeParams;
use crate::residual::{residual, PairData, XData};
use lidarcal_core::{Mat6, Pose};

/// An estimate with the pairs it rests on and its information.
pub(crate) struct Refined {
    pub(crate) a_from_b: Pose,
    pub(crate) inliers: Vec<usize>,
    pub(crate) outliers: usize,
    pub(crate) model: NoiseModel,
    pub(crate) converged: bool,
}

pub(crate) fn subset<'a>(data: &'a [PairData], idx: &[usize]) -> Vec<&'a PairData> {
    idx.iter().map(|&i| &data[i]).collect()
}

/// Rounds of: propagate covariances at the current estimate, gate outliers by chi-square,
/// Levenberg-Marquardt with a robust kernel, re-estimate the noise on the inliers.
///
/// The gate uses the predictive covariance `S_i + J_X C_X J_X^T` of each residual (the
/// estimate's own uncertainty included), so that a highly informative pair is not mistaken
/// for an outlier because the estimate without it is less accurate than the pair itself. The
/// first round, at the consensus estimate, gates `FIRST_ROUND_GATE_FACTOR` times looser.
pub(crate) fn robust_refine(
    data: &[PairData],
    usable: &[usize],
    initial: &Pose,
    given: bool,
    params: &HandEyeParams,
) -> Result<Refined, HandEyeError> {
    const FIRST_ROUND_GATE_FACTOR: f64 = 10.0;
    let mut x = *initial;
    let all = subset(data, usable);
    let (mut model, mut w_all) = initial_model_and_weights(&all, &x, given);
    let mut inliers: Vec<usize> = Vec::new();
    let mut converged = false;
    let mut cov_x: Option<Mat6> = None;
    for round in 0..params.reweighting_rounds.max(1) {
        let gate = params.outlier_chi2
            * if round == 0 {
                FIRST_ROUND_GATE_FACTOR
            } else {
                1.0
            };
        if round > 0 {
            // Cheap check with the previous weights first: a stable inlier set ends the loop.
            let keep = gate_inliers(&all, &w_all, &x, &model, cov_x.as_ref(), gate);
            if round > 1 && keep.iter().map(|&k| usable[k]).eq(inliers.iter().copied()) {
                break; // the last refinement already used exactly these pairs
            }
            w_all = weights(&all, &XData::new(&x), &model);
        }
        let keep = gate_inliers(&all, &w_all, &x, &model, cov_x.as_ref(), gate);
        let gated: Vec<usize> = keep.iter().map(|&k| usable[k]).collect();
        inliers = gated;
        if inliers.len() < params.min_informative_pairs {
            return Err(HandEyeError::NoConsensus(format!(
                "only {} of {} pairs agree with the best hypothesis",
                inliers.len(),
                usable.len()
            )));
        }
        let sub: Vec<&PairData> = keep.iter().map(|&k| all[k]).collect();
        let wi: Vec<Mat6> = keep.iter().map(|&k| w_all[k]).collect();
        let out = refine(&sub, &wi, &x, &full_basis(), params.kernel, &params.lm);
        x = out.a_from_b;
        converged = out.converged;
        let before = model;
        model = noise_model_fast(&sub, &x, &before, given);
        let ratio = model_ratio(&before, &model);
        cov_x = out
            .information
            .pseudo_inverse(1e-12 * out.information.norm())
            .ok()
            .map(|c| c * ratio);
    }
    Ok(Refined {
        a_from_b: x,
        outliers: usable.len() - inliers.len(),
        inliers,
        model,
        converged,
    })
}

/// The first noise model (robust, at the consensus estimate) and the weights it gives.
fn initial_model_and_weights(all: &[&PairData], x: &Pose, given: bool) -> (NoiseModel, Vec<Mat6>) {
    let xd = XData::new(x);
    let model = estimate_noise(all, &xd, given, NoiseEstimate::Robust);
    let w = match model {
        // The given covariances' weights divided by the factor (as `weights` would give, up
        // to rounding, without a second inversion per pair).
        NoiseModel::Given {
            variance_factor, ..
        } if given => weights(all, &xd, &NoiseModel::given(1.0))
            .into_iter()
            .map(|w| w / variance_factor)
            .collect(),
        _ => weights(all, &xd, &model),
    };
    (model, w)
}

/// How much larger the new model's variances are than the old one's (for rescaling a
/// covariance computed with the old weights; the largest component ratio, so that the
/// rescaled covariance errs on the large side).
fn model_ratio(old: &NoiseModel, new: &NoiseModel) -> f64 {
    let ratio = |a: f64, b: f64| if a > 0.0 { (b / a).powi(2) } else { 1.0 };
    match (old, new) {
        (
            NoiseModel::Given {
                variance_factor: f0,
                drift_factor: d0,
                extra_rot_std_rad: r0,
                extra_trans_std_m: t0,
            },
            NoiseModel::Given {
                variance_factor: f1,
                drift_factor: d1,
                extra_rot_std_rad: r1,
                extra_trans_std_m: t1,
            },
        ) => (f1 / f0)
            .max(ratio(d0.sqrt(), d1.sqrt()))
            .max(ratio(*r0, *r1))
            .max(ratio(*t0, *t1)),
        (
            NoiseModel::Isotropic {
                rot_std_rad: r0,
                trans_std_m: t0,
            },
            NoiseModel::Isotropic {
                rot_std_rad: r1,
                trans_std_m: t1,
            },
        ) => ratio(*r0, *r1).max(ratio(*t0, *t1)),
        _ => 1.0,
    }
}

/// Re-estimate the noise on the inliers `sub` (isotropic levels, or the variance components
/// of the given covariances, started from the current variance factor).
fn noise_model_fast(sub: &[&PairData], x: &Pose, model: &NoiseModel, given: bool) -> NoiseModel {
    let factor = match model {
        NoiseModel::Given {
            variance_factor, ..
        } => *variance_factor,
        NoiseModel::Isotropic { .. } => 1.0,
    };
    estimate_noise(
        sub,
        &XData::new(x),
        given,
        NoiseEstimate::Components(factor),
    )
}

/// Positions in `all` whose chi-square is within `gate`. A pair over the gate with the plain
/// weights gets a second chance with its predictive covariance (the estimate's own
/// uncertainty added), which only ever lowers the chi-square.
fn gate_inliers(
    all: &[&PairData],
    w: &[Mat6],
    x: &Pose,
    model: &NoiseModel,
    cov_x: Option<&Mat6>,
    gate: f64,
) -> Vec<usize> {
    let xd = XData::new(x);
    (0..all.len())
        .filter(|&k| {
            let p = &all[k];
            let r = residual(p, &xd);
            if mahalanobis_sq(&r, &w[k]) <= gate {
                return true;
            }
            let Some(c) = cov_x else { return false };
            let (r, j) = crate::residual::residual_and_jacobian(p, &xd);
            let s = model.residual_covariance(p, &xd, &r) + j * c * j.transpose();
            mahalanobis_sq(&r, &crate::noise::information_of(&s)) <= gate
        })
        .collect()
}
