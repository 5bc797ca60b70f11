//! The Cramer-Rao lower bound of the consecutive-pair model, with b's clock known and with
//! its terms (offset, rate) unknowns beside the extrinsic, and how much an estimated clock
//! widened an estimate's covariance.
//!
//! For each pair, with the residual `e_i(X)` of [`crate::residual`] and its Jacobians `J_X`,
//! `J_a`, `J_b` at the truth, the Fisher information of X is
//! `sum_i J_X^T (J_a S_a J_a^T + J_b S_b J_b^T)^-1 J_X`; its inverse bounds the covariance of
//! any unbiased estimate of X (right perturbation, x y z rx ry rz).

use crate::noise::information_of;
use crate::residual::{noise_jacobians, residual_and_jacobian, PairData, XData};
pub use crate::time_offset::ClockColumn;
use lidarcal_core::{Mat6, Pose, Vec6};
use nalgebra::DMatrix;

/// Fisher information of `a_from_b` for the true motions `pairs`, each motion with the
/// covariance it carries or else `s_a` / `s_b`.
pub fn fisher_information(pairs: &[PairData], a_from_b: &Pose, s_a: &Mat6, s_b: &Mat6) -> Mat6 {
    let x = XData::new(a_from_b);
    let mut info = Mat6::zeros();
    for p in pairs {
        let (r, jx) = residual_and_jacobian(p, &x);
        let (ja, jb) = noise_jacobians(p, &x, &r);
        let sa = p.cov_a.unwrap_or(*s_a);
        let sb = p.cov_b.unwrap_or(*s_b);
        let cov = ja * sa * ja.transpose() + jb * sb * jb.transpose();
        info += jx.transpose() * information_of(&cov) * jx;
    }
    info
}

/// RMSE bounds `(rotation [rad], translation [m])` from an information matrix, restricted to
/// the subspace spanned by `basis` (6 x k; the identity for all six directions).
///
/// Returns the square roots of the traces of the rotation and translation blocks of
/// `basis (basis^T I basis)^-1 basis^T`.
pub fn rmse_bounds(information: &Mat6, basis: &DMatrix<f64>) -> Option<(f64, f64)> {
    let info = DMatrix::from_column_slice(6, 6, information.as_slice());
    let reduced = basis.transpose() * info * basis;
    let cov = basis * reduced.cholesky()?.inverse() * basis.transpose();
    let rot = (3..6).map(|i| cov[(i, i)]).sum::<f64>().sqrt();
    let trans = (0..3).map(|i| cov[(i, i)]).sum::<f64>().sqrt();
    Some((rot, trans))
}

/// The Fisher information of `a_from_b` and of b's clock terms `clock` (rows and columns
/// x y z rx ry rz, then one per term) for the true motions `pairs`: b's motion over a pair is
/// taken at the shifted times on b's trajectory, so the residual moves with an offset as
/// `J_b v_i` (`v_i` the pair's offset rate, [`lidarcal_core::MotionPair::b_rate`]) times each
/// term's lever at the pair's middle (1 for the offset, `t - t_ref` for a rate, see
/// [`ClockColumn`]). A pair without an offset rate informs only the extrinsic.
pub fn fisher_information_with_clock(
    pairs: &[PairData],
    a_from_b: &Pose,
    s_a: &Mat6,
    s_b: &Mat6,
    clock: &[ClockColumn],
) -> DMatrix<f64> {
    let x = XData::new(a_from_b);
    let n = 6 + clock.len();
    let mut info = DMatrix::<f64>::zeros(n, n);
    for p in pairs {
        let (r, jx) = residual_and_jacobian(p, &x);
        let (ja, jb) = noise_jacobians(p, &x, &r);
        let sa = p.cov_a.unwrap_or(*s_a);
        let sb = p.cov_b.unwrap_or(*s_b);
        let w = information_of(&(ja * sa * ja.transpose() + jb * sb * jb.transpose()));
        let jd = p.rate_b.map_or_else(Vec6::zeros, |v| jb * v);
        let middle = 0.5 * (p.t0_s + p.t1_s);
        let mut j = DMatrix::<f64>::zeros(6, n);
        j.view_mut((0, 0), (6, 6)).copy_from(&jx);
        for (c, column) in clock.iter().enumerate() {
            j.column_mut(6 + c).copy_from(&(jd * column.lever(middle)));
        }
        let wd = DMatrix::from_column_slice(6, 6, w.as_slice());
        info += j.transpose() * wd * &j;
    }
    info
}

/// The extrinsic's RMSE bounds `(rotation [rad], translation [m])` with b's clock known and
/// with its terms unknowns, and each clock term's own standard deviation bound.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockBounds {
    /// The clock known: the extrinsic's block of the information alone.
    pub known: (f64, f64),
    /// The clock's terms estimated too: the extrinsic's block of the inverse of the whole.
    pub unknown: (f64, f64),
    /// Each clock term's bound [s, or s per s for a rate].
    pub clock_std: Vec<f64>,
}

/// [`ClockBounds`] from an information of [`fisher_information_with_clock`], restricted to the
/// extrinsic's directions `basis` (6 x k); `None` when singular there.
pub fn rmse_bounds_with_clock(
    information: &DMatrix<f64>,
    basis: &DMatrix<f64>,
) -> Option<ClockBounds> {
    let n = information.nrows();
    let (k, m) = (basis.ncols(), n - 6);
    let mut full = DMatrix::<f64>::zeros(n, k + m);
    full.view_mut((0, 0), (6, k)).copy_from(basis);
    for c in 0..m {
        full[(6 + c, k + c)] = 1.0;
    }
    let known_info = Mat6::from_fn(|r, c| information[(r, c)]);
    let known = rmse_bounds(&known_info, basis)?;
    let cov = &full
        * (full.transpose() * information * &full)
            .cholesky()?
            .inverse()
        * full.transpose();
    let rot = (3..6).map(|i| cov[(i, i)]).sum::<f64>().sqrt();
    let trans = (0..3).map(|i| cov[(i, i)]).sum::<f64>().sqrt();
    Some(ClockBounds {
        known,
        unknown: (rot, trans),
        clock_std: (6..n).map(|i| cov[(i, i)].max(0.0).sqrt()).collect(),
    })
}

/// How much estimating the clock widened the extrinsic's uncertainty: the marginal covariance
/// (clock estimated) against the conditional one (clock known).
#[derive(Clone, Debug, PartialEq)]
pub struct Widening {
    /// Root of the rotation variances, marginal over conditional.
    pub rotation: f64,
    /// Root of the translation variances, marginal over conditional.
    pub translation: f64,
    /// The direction of the extrinsic (right perturbation, x y z rx ry rz, unit length) whose
    /// standard deviation the clock widened the most.
    pub most: Vec6,
    /// Its standard deviation, marginal over conditional.
    pub most_ratio: f64,
}

/// [`Widening`] of `marginal` over `conditional` (both 6x6, on the directions the data
/// determine; zero elsewhere); `None` when the conditional covariance is zero.
pub fn widening(conditional: &Mat6, marginal: &Mat6) -> Option<Widening> {
    let block = |m: &Mat6, from: usize| (from..from + 3).map(|i| m[(i, i)].max(0.0)).sum::<f64>();
    let ratio = |from: usize| {
        let c = block(conditional, from);
        (c > 0.0).then(|| (block(marginal, from) / c).sqrt())
    };
    let (rotation, translation) = (ratio(3).unwrap_or(1.0), ratio(0).unwrap_or(1.0));
    // Whitened by the conditional covariance on its range, the largest eigenvalue of the
    // marginal one is the most widened direction's variance ratio.
    let eig = conditional.symmetric_eigen();
    let top = eig.eigenvalues.max();
    if !(top > 0.0) {
        return None;
    }
    let keep: Vec<usize> = (0..6)
        .filter(|&i| eig.eigenvalues[i] > 1e-12 * top)
        .collect();
    let w = DMatrix::from_fn(6, keep.len(), |r, c| {
        eig.eigenvectors[(r, keep[c])] / eig.eigenvalues[keep[c]].sqrt()
    });
    let md = DMatrix::from_column_slice(6, 6, marginal.as_slice());
    let inner = (w.transpose() * md * &w).symmetric_eigen();
    let best = inner.eigenvalues.imax();
    let half = DMatrix::from_fn(6, keep.len(), |r, c| {
        eig.eigenvectors[(r, keep[c])] * eig.eigenvalues[keep[c]].sqrt()
    });
    let v = half * inner.eigenvectors.column(best);
    let most = Vec6::from_column_slice(v.as_slice()).normalize();
    Some(Widening {
        rotation,
        translation,
        most,
        most_ratio: inner.eigenvalues[best].max(0.0).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{se3, MotionPair};

    fn pairs(with_rates: bool) -> (Vec<PairData>, Pose) {
        let x = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.4, -0.3, 1.1));
        let data = (0..60)
            .map(|k| {
                let s = k as f64;
                let a = se3::exp(&Vec6::new(
                    0.3 * (0.7 * s).sin(),
                    0.2 * (1.3 * s).cos(),
                    0.1,
                    0.2 * (0.9 * s).sin(),
                    0.15 * (1.1 * s).cos(),
                    0.25 * (0.5 * s).sin(),
                ));
                let rate = Vec6::new(
                    0.1 * s.cos(),
                    0.05,
                    -0.02 * s.sin(),
                    0.3 * (2.0 * s).sin(),
                    0.1,
                    -0.2 * s.cos(),
                );
                PairData::new(&MotionPair {
                    t0_s: 0.2 * s,
                    t1_s: 0.2 * s + 0.2,
                    a_motion: a,
                    b_motion: x.inverse() * a * x,
                    a_covariance: None,
                    b_covariance: None,
                    a_drift_covariance: None,
                    b_drift_covariance: None,
                    b_rate: with_rates.then_some(rate),
                    b_rate_noise_gain: None,
                })
            })
            .collect();
        (data, x)
    }

    fn noise() -> Mat6 {
        Mat6::from_diagonal(&Vec6::new(2.5e-5, 2.5e-5, 2.5e-5, 3e-6, 3e-6, 3e-6))
    }

    /// An unknown clock never narrows the extrinsic's bound; with no offset rate anywhere
    /// (constant velocity) the clock is not determined and there is no bound.
    #[test]
    fn an_unknown_clock_widens_the_bound_or_is_not_determined() {
        let (data, x) = pairs(true);
        let clock = [ClockColumn::Offset, ClockColumn::Rate { t_ref_s: 6.0 }];
        let info = fisher_information_with_clock(&data, &x, &noise(), &noise(), &clock);
        let known = fisher_information(&data, &x, &noise(), &noise());
        assert!((Mat6::from_fn(|r, c| info[(r, c)]) - known).norm() < 1e-9 * known.norm());
        let b = rmse_bounds_with_clock(&info, &crate::mle::full_basis()).unwrap();
        assert!(b.unknown.0 >= b.known.0 * (1.0 - 1e-12));
        assert!(b.unknown.1 >= b.known.1 * (1.0 - 1e-12));
        assert!(b.clock_std.iter().all(|s| s.is_finite() && *s > 0.0));
        let (still, x) = pairs(false);
        let info = fisher_information_with_clock(&still, &x, &noise(), &noise(), &clock);
        assert!(rmse_bounds_with_clock(&info, &crate::mle::full_basis()).is_none());
    }

    /// The most widened direction of a covariance raised along one direction is that
    /// direction, by the ratio of its standard deviations.
    #[test]
    fn the_widening_names_the_direction_the_clock_took() {
        let conditional = Mat6::from_diagonal(&Vec6::new(4.0, 1.0, 1.0, 0.01, 0.01, 0.01));
        let c = Vec6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let marginal = conditional + c * c.transpose() * 3.0;
        let w = widening(&conditional, &marginal).unwrap();
        assert!((w.most.dot(&c).abs() - 1.0).abs() < 1e-9, "{:?}", w.most);
        assert!((w.most_ratio - 2.0).abs() < 1e-9);
        assert!((w.translation - (9.0_f64 / 6.0).sqrt()).abs() < 1e-12);
        assert!((w.rotation - 1.0).abs() < 1e-12);
        assert!(widening(&Mat6::zeros(), &marginal).is_none());
    }
}
