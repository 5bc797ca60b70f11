//! The Cramer-Rao lower bound of the consecutive-pair model.
//!
//! For each pair, with the residual `e_i(X)` of [`crate::residual`] and its Jacobians `J_X`,
//! `J_a`, `J_b` at the truth, the Fisher information of X is
//! `sum_i J_X^T (J_a S_a J_a^T + J_b S_b J_b^T)^-1 J_X`; its inverse bounds the covariance of
//! any unbiased estimate of X (right perturbation, x y z rx ry rz).

use crate::noise::information_of;
use crate::residual::{noise_jacobians, residual_and_jacobian, PairData, XData};
use lidarcal_core::{Mat6, Pose};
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
