//! The hand-eye stage end to end: select pairs, initial guess, robust weighted refinement,
//! observability, covariance and the seed's evaluation table.

use crate::closed_form::ClosedForm;
use crate::error::HandEyeError;
use crate::held::{decoupled, hold_unobservable, solve_information};
use crate::loop_consistency::{loop_stats, pair_variances};
use crate::mle::{mahalanobis_sq, normal_equations};
use crate::noise::{weights, NoiseModel};
use crate::noise_estimate::{estimate_noise, NoiseEstimate};
use crate::noise_information::{
    larger, noise_information, simulated_noise_information, without_noise,
};
use crate::observability::{analyse, ObservabilityReport};
use crate::params::{HandEyeParams, Kernel, Method};
use crate::residual::{residual, PairData, XData};
use crate::robust::Refined;
use crate::select::{select_pairs, Selection};
use crate::split::{split_check, SplitCheck};
use lidarcal_core::result::{LoopStats, PairCounts};
use lidarcal_core::{Extrinsic, FramePair, Mat6, MotionPair, Pose, Vec6};
use nalgebra::DMatrix;

/// Variance given to a direction the data do not determine (and no prior covers) [m^2 or
/// rad^2]: the workspace's marker of "unknown", not an estimate.
pub const UNOBSERVABLE_VARIANCE: f64 = lidarcal_core::UNKNOWN_VARIANCE;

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
    /// How much the residuals' correlation in time raised the reported uncertainty over the
    /// noise model's (largest standard-deviation ratio; 1 when it did not).
    pub correlation_inflation: f64,
    /// Indices of the pairs in the final estimate.
    pub inliers: Vec<usize>,
    /// Levenberg-Marquardt converged (always true for closed forms).
    pub converged: bool,
    /// The frames: `a_from_b` is `frames.child` in `frames.parent`.
    pub frames: FramePair,
    /// The model check of the two halves of the recording (maximum likelihood only); when
    /// they disagree, `covariance` includes their difference.
    pub split: Option<SplitCheck>,
}

impl HandEyeSolution {
    /// The estimate as a rig-level extrinsic (the clock offset is the association's, 0 here).
    pub fn extrinsic(&self) -> Extrinsic {
        Extrinsic {
            frames: self.frames.clone(),
            parent_from_child: self.a_from_b,
            covariance: self.covariance,
            time_offset_s: 0.0,
        }
    }
}

/// Calibrate `parent_from_child` (`a_from_b`, the frames named by `frames`) from motion
/// pairs.
///
/// The maximum-likelihood path (the default) starts from sample consensus, refines with the
/// weighted robust solve, and holds what the motion cannot determine at the prior; a closed
/// form is a comparison method: its estimate is evaluated and reported as is. Both are then
/// judged alike (observability, covariance, loop consistency).
pub fn calibrate(
    pairs: &[MotionPair],
    frames: &FramePair,
    prior: Option<&Prior>,
    params: &HandEyeParams,
) -> Result<HandEyeSolution, HandEyeError> {
    let data: Vec<PairData> = pairs.iter().map(PairData::new).collect();
    // The seed's r_i test and the informativeness test.
    let sel = select_pairs(&data, params);
    check_enough(&sel, pairs.len(), params)?;
    let given = sel
        .usable
        .iter()
        .all(|&i| usable_covariance(&data[i].cov_a) && usable_covariance(&data[i].cov_b));
    let estimate = match params.method {
        Method::Mle => maximum_likelihood(&data, &sel, given, params)?,
        Method::ClosedForm(c) => closed_form(c, &data, &sel, given)?,
    };
    let used: Vec<&PairData> = estimate.refined.inliers.iter().map(|&i| &data[i]).collect();
    let mut judged = judge(&used, &estimate, frames, params)?;
    let mut passes = 0;
    let (a_from_b, initial, converged, covariance, observable_covariance, inflation, split) = loop {
        let (a_from_b, initial, converged) = match params.method {
            Method::Mle => hold_unobservable(
                &used,
                &estimate.refined,
                &estimate.initial,
                &judged.report,
                prior.map(|p| &p.a_from_b),
                params,
            ),
            Method::ClosedForm(_) => (estimate.refined.a_from_b, estimate.initial, true),
        };
        let held = match params.method {
            Method::Mle => decoupled(
                &judged.report,
                &solve_information(&used, &estimate.refined, estimate.kernel),
            ),
            Method::ClosedForm(_) => decoupled(&judged.report, &Mat6::zeros()),
        };
        let (mut covariance, mut observable_covariance, inflation) = covariance_of(
            &judged.information,
            &judged.meat,
            &judged.report,
            &held,
            prior,
        );
        let split = match params.method {
            Method::Mle => split_check(
                &used,
                &a_from_b,
                &estimate.refined.model.not_below_given(),
                &judged.report.observable_basis,
                params.kernel,
                &params.lm,
            ),
            Method::ClosedForm(_) => None,
        };
        let disagree = split.as_ref().is_some_and(|s| s.disagree());
        if let Some(s) = split.as_ref().filter(|s| s.disagree()) {
            covariance = s.widened(&covariance);
            observable_covariance = s.widened(&observable_covariance);
        }
        // The stated covariance can be wider than the information the directions were judged
        // by: judged again, what it leaves undetermined is held too (a few passes at most:
        // each holds at least one more direction).
        let why = widening(inflation, disagree);
        let again = (passes < 6)
            .then(|| {
                crate::observability::widened(
                    &judged.report,
                    &observable_covariance,
                    &estimate.refined.a_from_b,
                    frames,
                    &params.observability,
                    &why,
                )
            })
            .flatten();
        match again {
            Some(report) if report.observable_basis.ncols() == 0 => {
                let reason = report
                    .unobservable
                    .last()
                    .map_or(String::new(), |d| d.reason.clone());
                return Err(HandEyeError::NothingObservable(reason));
            }
            Some(report) => {
                judged.report = report;
                passes += 1;
            }
            None => {
                break (
                    a_from_b,
                    initial,
                    converged,
                    covariance,
                    observable_covariance,
                    inflation,
                    split,
                )
            }
        }
    };
    let correlation_inflation = inflation;
    let refined = estimate.refined;
    let variances = pair_variances(&used, &a_from_b, &refined.model);
    let counts = PairCounts {
        used: refined.inliers.len(),
        rejected_by_covariance: sel.rejected_by_covariance,
        rejected_as_outliers: refined.outliers,
        uninformative: pairs.len() - sel.rejected_by_covariance - estimate.candidates,
    };
    Ok(HandEyeSolution {
        a_from_b,
        initial_a_from_b: initial,
        covariance,
        observable_covariance,
        loop_initial: loop_stats(&used, &initial, &variances),
        loop_final: loop_stats(&used, &a_from_b, &variances),
        observability: judged.report,
        counts,
        noise: refined.model,
        correlation_inflation,
        inliers: refined.inliers,
        converged,
        frames: frames.clone(),
        split,
    })
}

/// What widened the stated covariance beyond the information, for the reasons of the
/// directions it leaves undetermined ([`crate::observability::widened`]).
fn widening(inflation: f64, halves_disagree: bool) -> String {
    let mut causes = Vec::new();
    if inflation > 1.0 + 1e-9 {
        causes.push(format!(
            "its uncertainty x{inflation:.1} the noise model's: the residuals of overlapping pairs are correlated in time"
        ));
    }
    if halves_disagree {
        causes.push("widened by the disagreement of the recording's two halves".to_string());
    }
    if causes.is_empty() {
        "as the covariance states it".to_string()
    } else {
        format!("as stated, {}", causes.join("; "))
    }
}

/// An estimate before it is judged: the refined pose with its pairs and noise model, where it
/// started, the kernel its cost used, and how many pairs it could have used.
struct Estimate {
    refined: Refined,
    initial: Pose,
    kernel: Kernel,
    candidates: usize,
}

/// Sample consensus, then the weighted robust maximum likelihood with outlier gating.
fn maximum_likelihood(
    data: &[PairData],
    sel: &Selection,
    given: bool,
    params: &HandEyeParams,
) -> Result<Estimate, HandEyeError> {
    let initial = crate::consensus::consensus(data, &sel.rotating, &sel.usable, &params.consensus)
        .ok_or_else(|| {
            HandEyeError::NoConsensus("no two rotating pairs have different rotation axes".into())
        })?;
    let refined = crate::robust::robust_refine(data, &sel.usable, &initial, given, params)?;
    Ok(Estimate {
        refined,
        initial,
        kernel: params.kernel,
        candidates: sel.usable.len(),
    })
}

/// A closed form on the rotating pairs, evaluated as it is (least squares, no kernel).
fn closed_form(
    c: ClosedForm,
    data: &[PairData],
    sel: &Selection,
    given: bool,
) -> Result<Estimate, HandEyeError> {
    let refs: Vec<&PairData> = sel.rotating.iter().map(|&i| &data[i]).collect();
    let initial = c.solve(&refs).map_err(|source| HandEyeError::ClosedForm {
        method: c.name(),
        source,
    })?;
    Ok(Estimate {
        refined: evaluate_at(data, &sel.rotating, &initial, given),
        initial,
        kernel: Kernel::None,
        candidates: sel.rotating.len(),
    })
}

/// What the data say about an estimate: its information, the HAC meat, and which
/// directions they determine.
struct Judged {
    information: Mat6,
    meat: crate::serial::Meat,
    report: ObservabilityReport,
}

/// Judge observability, and report, with a noise model never more optimistic than the given
/// covariances: the variance factor is used as estimated for the weights, but not below 1 for
/// the information and covariance.
fn judge(
    used: &[&PairData],
    estimate: &Estimate,
    frames: &FramePair,
    params: &HandEyeParams,
) -> Result<Judged, HandEyeError> {
    let x = &estimate.refined.a_from_b;
    let xd = XData::new(x);
    let reporting = estimate.refined.model.not_below_given();
    let w = weights(used, &xd, &reporting);
    // The information the motion shows above its noise: each pair weighted as the robust
    // cost weighs it, but a rotation within the noise counts as no rotation (its linearisation
    // would credit noise with information about the extrinsic's rotation, and, through the
    // lever arm, about its translation).
    let signal = above_noise(used, &xd, &reporting);
    let signal_refs: Vec<&PairData> = signal.iter().collect();
    let kernel_weighted: Vec<Mat6> = used
        .iter()
        .zip(&w)
        .map(|(p, w)| w * estimate.kernel.weight(mahalanobis_sq(&residual(p, &xd), w)))
        .collect();
    let measured = normal_equations(&signal_refs, &kernel_weighted, x, Kernel::None).0;
    // The noise's share: b's lateral translation noise exactly, every other way by
    // simulation; the larger of the two in each direction.
    let exact = noise_information(&signal_refs, &kernel_weighted, &xd, &reporting);
    let simulated = simulated_noise_information(&signal_refs, &kernel_weighted, x, &reporting);
    let information = without_noise(&measured, &larger(&exact, &simulated));
    let meat = crate::serial::hac_meat(used, &w, x, estimate.kernel);
    let report = analyse(&information, &signal_refs, x, frames, &params.observability);
    if report.observable_basis.ncols() == 0 {
        let why = report
            .unobservable
            .first()
            .map_or(String::new(), |d| d.reason.clone());
        return Err(HandEyeError::NothingObservable(why));
    }
    Ok(Judged {
        information,
        meat,
        report,
    })
}

/// A pair's rotation counts as motion when its angle exceeds this many standard deviations
/// of the rotation noise of its residual (both sensors' motions): a pure-noise rotation of 3
/// components exceeds it with a probability below 0.2%.
const ROTATION_SIGNAL_SIGMAS: f64 = 3.0;

/// The pairs as the motion determines them: a pair whose two rotations are both within
/// [`ROTATION_SIGNAL_SIGMAS`] of its rotation noise keeps its translations but not its
/// rotations.
fn above_noise(used: &[&PairData], x: &XData, model: &NoiseModel) -> Vec<PairData> {
    used.iter()
        .map(|p| {
            let r = residual(p, x);
            let c = model.residual_covariance(p, x, &r);
            let sigma = (c.fixed_view::<3, 3>(3, 3).trace().max(0.0) / 3.0).sqrt();
            let angle = p.angle_a().max(p.angle_b());
            if angle > ROTATION_SIGNAL_SIGMAS * sigma {
                (*p).clone()
            } else {
                PairData {
                    ra: lidarcal_core::Mat3::identity(),
                    rb: lidarcal_core::Mat3::identity(),
                    ..(*p).clone()
                }
            }
        })
        .collect()
}

/// A given covariance is used when it is positive definite; otherwise the noise is estimated.
fn usable_covariance(c: &Option<Mat6>) -> bool {
    c.is_some_and(|m| m.cholesky().is_some())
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

fn evaluate_at(data: &[PairData], idx: &[usize], x: &Pose, given: bool) -> Refined {
    Refined {
        a_from_b: *x,
        inliers: idx.to_vec(),
        outliers: 0,
        model: estimate_noise(
            &crate::robust::subset(data, idx),
            &XData::new(x),
            given,
            NoiseEstimate::ComponentsFromMean,
        ),
        converged: true,
    }
}

/// Covariance on the observable subspace: the inverse information of the noise model, raised
/// to the HAC sandwich wherever the residuals' correlation in time says the error is larger (see
/// [`crate::serial`]); the prior's covariance (or [`UNOBSERVABLE_VARIANCE`]) on the
/// unobservable directions, carried along `held`, the decoupled directions a held value moves
/// the estimate along ([`crate::held`]). Also returns the largest std ratio of sandwich to
/// model.
fn covariance_of(
    information: &Mat6,
    meat: &crate::serial::Meat,
    report: &ObservabilityReport,
    held: &[Vec6],
    prior: Option<&Prior>,
) -> (Mat6, Mat6, f64) {
    let p = &report.observable_basis;
    let info = DMatrix::from_column_slice(6, 6, information.as_slice());
    let reduced = p.transpose() * &info * p;
    let inv = reduced
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| DMatrix::zeros(p.ncols(), p.ncols()));
    let to_mat6 = |m: DMatrix<f64>| Mat6::from_fn(|r, c| m[(r, c)]);
    let cov = to_mat6(p * &inv * p.transpose());
    let m = DMatrix::from_column_slice(6, 6, meat.m.as_slice());
    let sandwich = to_mat6(p * &inv * (p.transpose() * m * p) * &inv * p.transpose())
        * meat.small_sample_factor();
    let (mut cov, inflation) = crate::serial::at_least(&cov, &sandwich, meat.alike);
    let observable = cov;
    for (d, m) in report.unobservable.iter().zip(held) {
        let u = d.direction;
        let var = prior
            .and_then(|p| p.covariance)
            .map_or(UNOBSERVABLE_VARIANCE, |c| (c * u).dot(&u));
        cov += m * m.transpose() * var;
    }
    (cov, observable, inflation)
}
