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
use nalgebra::{DMatrix, DVector, Matrix2, Matrix6x2, Vector2};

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
    offset_step_within(pairs, solution, params, (f64::NEG_INFINITY, f64::INFINITY))
}

/// [`offset_step`] from the inlier pairs whose middle time lies in `[t_lo, t_hi)` alone (one
/// window of the recording), at the whole recording's solution.
pub fn offset_step_within(
    pairs: &[MotionPair],
    solution: &HandEyeSolution,
    params: &HandEyeParams,
    (t_lo, t_hi): (f64, f64),
) -> Option<OffsetStep> {
    let j = time_step(
        pairs,
        solution,
        params,
        &[ClockColumn::Offset],
        (t_lo, t_hi),
    )?;
    Some(OffsetStep {
        delta_s: j.delta[0],
        variance_s2: j.cov[(0, 0)],
        cross: j.cross.column(0).into_owned(),
        pairs_with_rate: j.pairs_with_rate,
    })
}

/// The joint linearisation of b's clock as an offset and a rate: b's stamp `t` was taken at
/// `t - d - r (t - t_ref)` on a's clock, `d` the offset at `t_ref` and `r` how fast b's clock
/// gains on a's (dimensionless; 1e-6 is one part per million).
#[derive(Clone, Debug, PartialEq)]
pub struct ClockStep {
    /// Gauss-Newton step of the offset at `t_ref` [s] and of the rate.
    pub delta: Vector2<f64>,
    /// Covariance of (offset [s], rate), the extrinsic's observable directions free.
    pub cov: Matrix2<f64>,
    /// Covariance of the extrinsic (right perturbation, x y z rx ry rz) with (offset, rate).
    pub cross: Matrix6x2<f64>,
    /// Pairs that carried an offset rate.
    pub pairs_with_rate: usize,
}

impl ClockStep {
    /// Standard deviation of the rate.
    pub fn rate_std(&self) -> f64 {
        self.cov[(1, 1)].sqrt()
    }

    /// What the clock's uncertainty adds to the extrinsic's covariance given the clock:
    /// `Σ_xc Σ_cc^-1 Σ_cx`.
    pub fn extrinsic_increase(&self) -> Mat6 {
        match self.cov.try_inverse() {
            Some(inv) => self.cross * inv * self.cross.transpose(),
            None => Mat6::zeros(),
        }
    }
}

/// The clock step at `solution` with b's clock rate free beside its offset, the rate's lever
/// the pair's middle time less `t_ref_s` (a's clock); `None` when the offset or the rate is not
/// determined (see [`offset_step`]; the rate also needs the offset's information spread in
/// time).
pub fn clock_step(
    pairs: &[MotionPair],
    solution: &HandEyeSolution,
    params: &HandEyeParams,
    t_ref_s: f64,
) -> Option<ClockStep> {
    let j = clock_system(
        pairs,
        solution,
        params,
        &[ClockColumn::Offset, ClockColumn::Rate { t_ref_s }],
    )?;
    Some(ClockStep {
        delta: Vector2::new(j.delta[0], j.delta[1]),
        cov: Matrix2::new(j.cov[(0, 0)], j.cov[(0, 1)], j.cov[(1, 0)], j.cov[(1, 1)]),
        cross: Matrix6x2::from_columns(&[
            j.cross.column(0).into_owned(),
            j.cross.column(1).into_owned(),
        ]),
        pairs_with_rate: j.pairs_with_rate,
    })
}

/// One parameter of b's clock in [`clock_system`]: how a pair's offset moves with it (its
/// lever, by the pair's middle time `t` on a's clock).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ClockColumn {
    /// The offset (lever 1).
    Offset,
    /// The rate about `t_ref_s` (lever `t - t_ref_s`).
    Rate {
        /// Where the rate's offset is the offset column's [s, a's clock].
        t_ref_s: f64,
    },
    /// A jump of b's clock at `at_s` (a's clock): the offset before it is the offset column's
    /// less the jump (lever -1 before `at_s`, 0 after), so the offset column holds after it.
    Jump {
        /// When b's clock was set [s, a's clock].
        at_s: f64,
    },
}

impl ClockColumn {
    pub(crate) fn lever(&self, t: f64) -> f64 {
        match *self {
            ClockColumn::Offset => 1.0,
            ClockColumn::Rate { t_ref_s } => t - t_ref_s,
            ClockColumn::Jump { at_s } if t < at_s => -1.0,
            ClockColumn::Jump { .. } => 0.0,
        }
    }
}

/// The joint Gauss-Newton system in the extrinsic's observable directions and the clock's
/// parameters `columns`, at a solution of the six-dimensional problem.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockSystem {
    /// Gauss-Newton step of each clock parameter.
    pub delta: DVector<f64>,
    /// Their covariance, the extrinsic's observable directions free.
    pub cov: DMatrix<f64>,
    /// Covariance of the extrinsic (right perturbation, x y z rx ry rz) with each.
    pub cross: nalgebra::Matrix6xX<f64>,
    /// Pairs that carried an offset rate.
    pub pairs_with_rate: usize,
}

impl ClockSystem {
    /// The step of parameter `c` in its standard deviations (its score: what adding it
    /// lowers the cost by is about the square).
    pub fn z(&self, c: usize) -> f64 {
        self.delta[c] / self.cov[(c, c)].sqrt()
    }
}

/// The clock's Gauss-Newton step and covariance for any set of `columns` (the offset among
/// them); `None` when one of them is not determined by the inlier pairs (its information
/// mostly what the rates' noise gives, see [`offset_step`]).
pub fn clock_system(
    pairs: &[MotionPair],
    solution: &HandEyeSolution,
    params: &HandEyeParams,
    columns: &[ClockColumn],
) -> Option<ClockSystem> {
    time_step(
        pairs,
        solution,
        params,
        columns,
        (f64::NEG_INFINITY, f64::INFINITY),
    )
}

fn time_step(
    pairs: &[MotionPair],
    solution: &HandEyeSolution,
    params: &HandEyeParams,
    columns: &[ClockColumn],
    (t_lo, t_hi): (f64, f64),
) -> Option<ClockSystem> {
    let data: Vec<PairData> = solution
        .inliers
        .iter()
        .filter_map(|&i| pairs.get(i))
        .filter(|p| (t_lo..t_hi).contains(&(0.5 * (p.t0_s + p.t1_s))))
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
    // The clock's columns: the offset's times each parameter's lever at the pair's middle
    // (the rate shifts a pair by r (t - t_ref), a jump the pairs before it by -s).
    let m = columns.len();
    let lever = |p: &PairData, c: usize| columns[c].lever(0.5 * (p.t0_s + p.t1_s));
    let (mut h_xx, mut g_x) = (Mat6::zeros(), Vec6::zeros());
    let mut h_xd = nalgebra::Matrix6xX::<f64>::zeros(m);
    let mut h_dd = DMatrix::<f64>::zeros(m, m);
    let mut g_d = DVector::<f64>::zeros(m);
    // What the rates' own noise (pose noise differenced over short spans) puts into h_dd: a
    // noisy rate is never zero, so without this a robot at constant velocity would seem to
    // determine the offset.
    let mut h_noise = DMatrix::<f64>::zeros(m, m);
    for (p, w) in used.iter().zip(&w) {
        let (r, jx) = residual_and_jacobian(p, &xd);
        let (_, jb) = noise_jacobians(p, &xd, &r);
        let jd = p.rate_b.map_or_else(Vec6::zeros, |v| jb * v);
        let k = kernel.weight(mahalanobis_sq(&r, w));
        let (wjx, wjd, wr) = (w * jx * k, w * jd * k, w * r * k);
        h_xx += jx.transpose() * wjx;
        g_x += jx.transpose() * wr;
        let noise = p.rate_noise_gain_b.map_or(0.0, |gain| {
            let rate_cov = model.motion_jitter(p).1 * gain;
            (jb.transpose() * w * jb * k).component_mul(&rate_cov).sum()
        });
        let hd = jd.dot(&wjd);
        let gd = jd.dot(&wr);
        let xd_col = jx.transpose() * wjd;
        for c in 0..m {
            let lc = lever(p, c);
            h_xd.column_mut(c).axpy(lc, &xd_col, 1.0);
            g_d[c] += lc * gd;
            for e in 0..m {
                let le = lever(p, e);
                h_dd[(c, e)] += lc * le * hd;
                h_noise[(c, e)] += lc * le * noise;
            }
        }
    }
    // The information the motion shows about each clock parameter beyond what noise alone
    // would give; mostly noise: the motion does not determine it.
    let signal = &h_dd - &h_noise;
    for c in 0..m {
        if !(signal[(c, c)] > (1.0 - NOISE_DOMINATED) * h_dd[(c, c)]) {
            return None;
        }
    }
    let h_dd = signal;
    // The joint system on the observable directions P and the clock.
    let basis = &solution.observability.observable_basis;
    let k = basis.ncols();
    let dense = |m: &Mat6| DMatrix::from_column_slice(6, 6, m.as_slice());
    let h_yy = basis.transpose() * dense(&h_xx) * basis;
    let h_yd = basis.transpose() * DMatrix::from_column_slice(6, m, h_xd.as_slice());
    let g_y = basis.transpose() * DVector::from_column_slice(g_x.as_slice());
    let mut big = DMatrix::zeros(k + m, k + m);
    big.view_mut((0, 0), (k, k)).copy_from(&h_yy);
    big.view_mut((0, k), (k, m)).copy_from(&h_yd);
    big.view_mut((k, 0), (m, k)).copy_from(&h_yd.transpose());
    big.view_mut((k, k), (m, m)).copy_from(&h_dd);
    let mut rhs = DVector::zeros(k + m);
    rhs.rows_mut(0, k).copy_from(&(-g_y));
    rhs.rows_mut(k, m).copy_from(&(-g_d));
    let cov = big.cholesky()?.inverse();
    let step = &cov * rhs;
    let cov_dd = cov.view((k, k), (m, m)).into_owned();
    if (0..m).any(|c| !(cov_dd[(c, c)] > 0.0 && cov_dd[(c, c)].is_finite())) {
        return None;
    }
    let cross_y = cov.view((0, k), (k, m)).into_owned();
    let cross = basis * cross_y;
    // The hand-eye stage raised its covariance where the residuals' correlation in time makes
    // the error larger; the clock, estimated from the same residuals, is raised alike.
    let f2 = solution.correlation_inflation.max(1.0).powi(2);
    Some(ClockSystem {
        delta: step.rows(k, m).into_owned(),
        cov: cov_dd * f2,
        cross: nalgebra::Matrix6xX::from_column_slice(cross.as_slice()) * f2,
        pairs_with_rate: with_rate,
    })
}
