//! The hand-eye stage end to end: select pairs, initial guess, robust weighted refinement,
//! observability, covariance and the seed's evaluation table.

use crate::error::HandEyeError;
use crate::loop_consistency::{loop_stats, pair_variances};
use crate::mle::{mahalanobis_sq, normal_equations, refine};
use crate::noise::{estimate_isotropic, estimate_variance_factor, weights, NoiseModel};
use crate::observability::{analyse, ObservabilityReport};
use crate::params::{HandEyeParams, Method};
use crate::residual::{residual, PairData, XData};
use crate::select::{select_pairs, Selection};
use lidarcal_core::result::{LoopStats, PairCounts};
use lidarcal_core::{Mat6, MotionPair, Pose};
use nalgebra::DMatrix;

/// Variance given to a direction the data do not determine (and no prior covers) [m^2 or
/// rad^2]: a marker of "unknown", not an estimate.
pub const UNOBSERVABLE_VARIANCE: f64 = 1e2;

/// A prior on the extrinsic: where unobservable directions are held.
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    /// The prior `a_from_b`.
    pub a_from_b: Pose,
    /// Its covariance (right perturbation), if known.
    pub covariance: Option<Mat6>,
}

/// Everything the hand-eye stage found.
#[derive(Clone, Debug)]
pub struct HandEyeSolution {
    /// The estimate `lidar_a_from_lidar_b`.
    pub a_from_b: Pose,
    /// The initial guess (consensus or closed form).
    pub initial_a_from_b: Pose,
    /// Covariance of a right perturbation of the estimate (x y z rx ry rz), with the prior's
    /// covariance or [`UNOBSERVABLE_VARIANCE`] along unobservable directions.
    pub covariance: Mat6,
    /// The part of `covariance` the data determine (zero along unobservable directions).
    pub observable_covariance: Mat6,
    /// Observability verdict.
    pub observability: ObservabilityReport,
    /// Pair bookkeeping.
    pub counts: PairCounts,
    /// Loop consistency at the initial guess.
    pub loop_initial: LoopStats,
    /// Loop consistency at the estimate.
    pub loop_final: LoopStats,
    /// The noise model used (given covariances or estimated levels).
    pub noise: NoiseModel,
    /// Indices of the pairs in the final estimate.
    pub inliers: Vec<usize>,
    /// Levenberg-Marquardt converged (always true for closed forms).
    pub converged: bool,
}

/// Calibrate `lidar_a_from_lidar_b` from consecutive motion pairs.
pub fn calibrate(
    pairs: &[MotionPair],
    prior: Option<&Prior>,
    params: &HandEyeParams,
) -> Result<HandEyeSolution, HandEyeError> {
    let data: Vec<PairData> = pairs.iter().map(PairData::new).collect();
    // The seed's r_i test and the informativeness test.
    let sel = select_pairs(&data, params);
    check_enough(&sel, pairs.len(), params)?;
    let initial = initial_guess(&data, &sel, params)?;
    let given = sel
        .usable
        .iter()
        .all(|&i| usable_covariance(&data[i].cov_a) && usable_covariance(&data[i].cov_b));
    // Weighted maximum likelihood with outlier gating (closed forms keep their estimate).
    let refined = match params.method {
        Method::Mle => crate::robust::robust_refine(&data, &sel.usable, &initial, given, params)?,
        Method::ClosedForm(_) => evaluate_at(&data, &sel.rotating, &initial, given),
    };
    let used: Vec<&PairData> = refined.inliers.iter().map(|&i| &data[i]).collect();
    // Judge observability on information never more optimistic than the given covariances.
    let judged = match refined.model {
        NoiseModel::Given { variance_factor } if variance_factor < 1.0 => {
            refined.information * variance_factor
        }
        _ => refined.information,
    };
    let report = analyse(&judged, &used, &refined.a_from_b, &params.observability);
    if report.observable_basis.ncols() == 0 {
        let why = report
            .unobservable
            .first()
            .map_or(String::new(), |d| d.reason.clone());
        return Err(HandEyeError::NothingObservable(why));
    }
    // Hold unobservable directions at the prior or the initial guess; re-solve the rest.
    let mut initial = initial;
    let (a_from_b, converged) = if report.unobservable.is_empty() || params.method != Method::Mle {
        (refined.a_from_b, refined.converged)
    } else {
        let start = prior.map_or_else(
            || zero_unobservable_translation(&initial, &report),
            |p| p.a_from_b,
        );
        initial = start;
        let w = weights(&used, &XData::new(&start), &refined.model);
        let out = refine(
            &used,
            &w,
            &start,
            &report.observable_basis,
            params.kernel,
            &params.lm,
        );
        // Refining the rotation turns the held direction a little: without a prior, zero the
        // held component again, so that it is exactly the stated default.
        let held = match prior {
            Some(_) => out.a_from_b,
            None => zero_unobservable_translation(&out.a_from_b, &report),
        };
        (held, out.converged)
    };
    let (covariance, observable_covariance) =
        covariance_of(&refined.information, &report, prior, &refined.model);
    let variances = pair_variances(&used, &a_from_b, &refined.model);
    let counts = PairCounts {
        used: refined.inliers.len(),
        rejected_by_covariance: sel.rejected_by_covariance,
        rejected_as_outliers: refined.outliers,
        uninformative: pairs.len() - sel.rejected_by_covariance - candidates(&sel, params).len(),
    };
    Ok(HandEyeSolution {
        a_from_b,
        initial_a_from_b: initial,
        covariance,
        observable_covariance,
        loop_initial: loop_stats(&used, &initial, &variances),
        loop_final: loop_stats(&used, &a_from_b, &variances),
        observability: report,
        counts,
        noise: refined.model,
        inliers: refined.inliers,
        converged,
    })
}

/// A given covariance is used when it is positive definite; otherwise the noise is estimated.
fn usable_covariance(c: &Option<Mat6>) -> bool {
    c.is_some_and(|m| m.cholesky().is_some())
}

fn candidates<'a>(sel: &'a Selection, params: &HandEyeParams) -> &'a [usize] {
    match params.method {
        Method::Mle => &sel.usable,
        Method::ClosedForm(_) => &sel.rotating,
    }
}

fn check_enough(sel: &Selection, total: usize, params: &HandEyeParams) -> Result<(), HandEyeError> {
    if sel.rotating.len() < params.min_informative_pairs {
        return Err(HandEyeError::TooFewInformativePairs {
            informative: sel.rotating.len(),
            total,
            rejected_by_covariance: sel.rejected_by_covariance,
            needed: params.min_informative_pairs,
            min_rotation_deg: params.min_rotation_deg,
        });
    }
    Ok(())
}

fn initial_guess(
    data: &[PairData],
    sel: &Selection,
    params: &HandEyeParams,
) -> Result<Pose, HandEyeError> {
    match params.method {
        Method::Mle => {
            crate::consensus::consensus(data, &sel.rotating, &sel.usable, &params.consensus)
                .ok_or_else(|| {
                    HandEyeError::NoConsensus(
                        "no two rotating pairs have different rotation axes".into(),
                    )
                })
        }
        Method::ClosedForm(c) => {
            let refs: Vec<&PairData> = sel.rotating.iter().map(|&i| &data[i]).collect();
            c.solve(&refs).map_err(|source| HandEyeError::ClosedForm {
                method: c.name(),
                source,
            })
        }
    }
}

/// An estimate with the pairs it rests on and its information.
pub(crate) struct Refined {
    pub(crate) a_from_b: Pose,
    pub(crate) inliers: Vec<usize>,
    pub(crate) outliers: usize,
    pub(crate) model: NoiseModel,
    pub(crate) information: Mat6,
    pub(crate) converged: bool,
}

fn noise_model(
    data: &[PairData],
    idx: &[usize],
    x: &Pose,
    given: bool,
    robust: bool,
) -> NoiseModel {
    let xd = XData::new(x);
    if !given {
        let refs: Vec<&PairData> = data.iter().collect();
        return estimate_isotropic(&refs, idx, &xd, robust);
    }
    let unit = NoiseModel::Given {
        variance_factor: 1.0,
    };
    let chi2: Vec<f64> = idx
        .iter()
        .map(|&i| {
            let r = residual(&data[i], &xd);
            mahalanobis_sq(
                &r,
                &crate::noise::information_of(&unit.residual_covariance(&data[i], &xd, &r)),
            )
        })
        .collect();
    NoiseModel::Given {
        variance_factor: estimate_variance_factor(&chi2, robust),
    }
}

pub(crate) fn subset<'a>(data: &'a [PairData], idx: &[usize]) -> Vec<&'a PairData> {
    idx.iter().map(|&i| &data[i]).collect()
}

fn evaluate_at(data: &[PairData], idx: &[usize], x: &Pose, given: bool) -> Refined {
    let model = noise_model(data, idx, x, given, false);
    let sub = subset(data, idx);
    let w = weights(&sub, &XData::new(x), &model);
    let (information, _) = normal_equations(&sub, &w, x, crate::params::Kernel::None);
    Refined {
        a_from_b: *x,
        inliers: idx.to_vec(),
        outliers: 0,
        model,
        information,
        converged: true,
    }
}

/// Covariance: the inverse information on the observable subspace; the prior's covariance
/// (or [`UNOBSERVABLE_VARIANCE`]) on the unobservable directions. Given covariances are
/// never made more optimistic by the variance factor.
fn covariance_of(
    information: &Mat6,
    report: &ObservabilityReport,
    prior: Option<&Prior>,
    model: &NoiseModel,
) -> (Mat6, Mat6) {
    let p = &report.observable_basis;
    let info = DMatrix::from_column_slice(6, 6, information.as_slice());
    let reduced = p.transpose() * &info * p;
    let inv = reduced
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::zeros(p.ncols(), p.ncols()));
    let obs = p * inv * p.transpose();
    let mut cov = Mat6::from_fn(|r, c| obs[(r, c)]);
    if let NoiseModel::Given { variance_factor } = model {
        if *variance_factor < 1.0 {
            cov /= *variance_factor;
        }
    }
    let observable = cov;
    for d in &report.unobservable {
        let u = d.direction;
        let var = prior
            .and_then(|p| p.covariance)
            .map_or(UNOBSERVABLE_VARIANCE, |c| (c * u).dot(&u));
        cov += u * u.transpose() * var;
    }
    (cov, observable)
}

/// Without a prior, an unobservable translation is held at zero: the initial guess has its
/// component along each unobservable translation direction (in frame a) removed, so that the
/// held value is a stated default rather than noise.
fn zero_unobservable_translation(initial: &Pose, report: &ObservabilityReport) -> Pose {
    let mut t = initial.translation.vector;
    for d in &report.unobservable {
        let u: lidarcal_core::Vec3 = d.direction.fixed_rows::<3>(0).into();
        if u.norm() > 0.5 {
            let n_a = (initial.rotation * u).normalize();
            t -= n_a * n_a.dot(&t);
        }
    }
    Pose::from_parts(nalgebra::Translation3::from(t), initial.rotation)
}
