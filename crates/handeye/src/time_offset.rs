//! The clock offset as a seventh unknown of the weighted hand-eye problem.
//!
//! With b's clock offset `d` (b's stamp `t` was taken at `t - d` on a's clock), b's motion over
//! a pair is taken at shifted times, `B_i(d)`; to first order `B_i(d + e) = B_i(d) Exp(v_i e)`
//! with `v_i` the pair's offset rate ([`lidarcal_core::MotionPair::b_rate`]). The residual's
//! derivative with respect to `d` is then `J_b v_i`, `J_b` its Jacobian with respect to a
//! right perturbation of B ([`crate::residual::noise_jacobians`]).
//!
//! [`offset_step`] linearises the joint problem at a solution of the six-dimensional one
//! (which holds `d` fixed): its Gauss-Newton step in `d`, with the extrinsic's observable
//! directions free (their correlation with `d` is what makes the step joint), and the joint
//! covariance of those directions and `d`. The caller re-forms the pairs at `d + step` and
//! solves again until the step vanishes (the pairs depend on `d` through interpolation, which
//! is why the loop lives where the trajectories are).

use crate::mle::mahalanobis_sq;
use crate::noise::weights;
use crate::params::{HandEyeParams, Kernel, Method};
use crate::residual::{noise_jacobians, residual_and_jacobian, PairData, XData};
use crate::solve::HandEyeSolution;
use lidarcal_core::{Mat6, MotionPair, Vec6};
use nalgebra::{DMatrix, DVector};

/// The offset counts as undetermined when more than this fraction of its information is what
/// the rates' noise alone would give (the same rule as the extrinsic's translation,
/// [`crate::noise_information`]).
pub const NOISE_DOMINATED: f64 = crate::noise_information::NOISE_DOMINATED;

/// The joint linearisation at a hand-eye solution.
#[derive(Clone, Debug, PartialEq)]
pub struct OffsetStep {
    /// Gauss-Newton step of the offset [s]: the joint optimum is at `d + delta_s`.
    pub delta_s: f64,
    /// Variance of the offset with the extrinsic's observable directions free [s^2].
    pub variance_s2: f64,
    /// Covariance of the extrinsic (right perturbation, x y z rx ry rz) with the offset.
    pub cross: Vec6,
    /// Pairs that carried an offset rate.
    pub pairs_with_rate: usize,
}

impl OffsetStep {
    /// Standard deviation of the offset [s].
    pub fn std_s(&self) -> f64 {
        self.variance_s2.sqrt()
    }

    /// What the offset's uncertainty adds to the extrinsic's covariance given the offset:
    /// `Σ_xd Σ_dd^-1 Σ_dx` (the marginal is the conditional plus this).
    pub fn extrinsic_increase(&self) -> Mat6 {
        self.cross * self.cross.transpose() / self.variance_s2
    }
}

/// The offset step and joint covariance at `solution`, the hand-eye estimate from `pairs` with
/// `params`; `None` when no inlier pair carries an offset rate or the offset is not determined
/// (the joint information is singular along it, or mostly what the rates' noise gives:
/// constant velocity, say). The information about the offset is counted beyond that noise's
/// expected share.
pub fn offset_step(
    pairs: &[MotionPair],
    solution: &HandEyeSolution,
    params: &HandEyeParams,
) -> Option<OffsetStep> {
    let data: Vec<PairData> = solution
        .inliers
        .iter()
        .filter_map(|&i| pairs.get(i))
        .map(PairData::new)
        .collect();
    let with_rate = data.iter().filter(|p| p.rate_b.is_some()).count();
    if with_rate == 0 {
        return None;
    }
    let used: Vec<&PairData> = data.iter().collect();
    let xd = XData::new(&solution.a_from_b);
    let model = solution.noise.not_below_given();
    let w = weights(&used, &xd, &model);
    let kernel = match params.method {
        Method::Mle => params.kernel,
        Method::ClosedForm(_) => Kernel::None,
    };
    let (mut h_xx, mut h_xd, mut h_dd) = (Mat6::zeros(), Vec6::zeros(), 0.0);
    // What the rates' own noise (pose noise differenced over short spans) puts into h_dd: a
    // noisy rate is never zero, so without this a robot at constant velocity would seem to
    // determine the offset.
    let mut h_noise = 0.0;
    let (mut g_x, mut g_d) = (Vec6::zeros(), 0.0);
    for (p, w) in used.iter().zip(&w) {
        let (r, jx) = residual_and_jacobian(p, &xd);
        let (_, jb) = noise_jacobians(p, &xd, &r);
        let jd = p.rate_b.map_or_else(Vec6::zeros, |v| jb * v);
        let k = kernel.weight(mahalanobis_sq(&r, w));
        let (wjx, wjd, wr) = (w * jx * k, w * jd * k, w * r * k);
        h_xx += jx.transpose() * wjx;
        h_xd += jx.transpose() * wjd;
        h_dd += jd.dot(&wjd);
        if let Some(gain) = p.rate_noise_gain_b {
            let rate_cov = model.motion_jitter(p).1 * gain;
            h_noise += (jb.transpose() * w * jb * k).component_mul(&rate_cov).sum();
        }
        g_x += jx.transpose() * wr;
        g_d += jd.dot(&wr);
    }
    // The information the motion shows about d beyond what noise alone would give; mostly
    // noise: the motion does not determine the offset.
    let signal = h_dd - h_noise;
    if !(signal > (1.0 - NOISE_DOMINATED) * h_dd) {
        return None;
    }
    let h_dd = signal;
    // The joint system on the observable directions P and d.
    let basis = &solution.observability.observable_basis;
    let k = basis.ncols();
    let dense = |m: &Mat6| DMatrix::from_column_slice(6, 6, m.as_slice());
    let col = |v: &Vec6| DVector::from_column_slice(v.as_slice());
    let h_yy = basis.transpose() * dense(&h_xx) * basis;
    let h_yd = basis.transpose() * col(&h_xd);
    let g_y = basis.transpose() * col(&g_x);
    let mut m = DMatrix::zeros(k + 1, k + 1);
    m.view_mut((0, 0), (k, k)).copy_from(&h_yy);
    m.view_mut((0, k), (k, 1)).copy_from(&h_yd);
    m.view_mut((k, 0), (1, k)).copy_from(&h_yd.transpose());
    m[(k, k)] = h_dd;
    let mut rhs = DVector::zeros(k + 1);
    rhs.rows_mut(0, k).copy_from(&(-g_y));
    rhs[k] = -g_d;
    let cov = m.cholesky()?.inverse();
    let step = &cov * rhs;
    let variance = cov[(k, k)];
    if !(variance > 0.0 && variance.is_finite()) {
        return None;
    }
    let cross_y = cov.view((0, k), (k, 1)).into_owned();
    let cross = basis * cross_y;
    // The hand-eye stage raised its covariance where the residuals' correlation in time makes
    // the error larger; the offset, estimated from the same residuals, is raised alike.
    let f2 = solution.correlation_inflation.max(1.0).powi(2);
    Some(OffsetStep {
        delta_s: step[k],
        variance_s2: variance * f2,
        cross: Vec6::from_column_slice(cross.as_slice()) * f2,
        pairs_with_rate: with_rate,
    })
}
