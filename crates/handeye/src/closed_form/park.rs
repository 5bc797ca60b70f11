//! Park & Martin (1994), "Robot sensor calibration: solving AX = XB on the Euclidean group".
//!
//! Rotation: the axes satisfy `alpha_i = R_X beta_i` with `alpha = Log(R_A)`,
//! `beta = Log(R_B)`; Park-Martin's `R_X = (M^T M)^-1/2 M^T`, `M = sum beta alpha^T` (eq. 11),
//! is the orthogonal Procrustes solution, computed here by SVD (Kabsch), which equals it
//! when `M` has full rank and stays defined (with the determinant fixed) when it does not.

use super::{translation::solve_translation, ClosedFormError};
use crate::residual::{log_mat, PairData};
use lidarcal_core::{Mat3, Pose};

/// Rotation `R_X` minimising `sum w_i |alpha_i - R_X beta_i|^2`.
pub fn procrustes_rotation(pairs: &[&PairData]) -> Option<Mat3> {
    let mut h = Mat3::zeros();
    for p in pairs {
        h += log_mat(&p.ra) * log_mat(&p.rb).transpose();
    }
    kabsch(&h)
}

/// The rotation `R` maximising `tr(R^T H)` for `H = sum alpha beta^T`.
pub fn kabsch(h: &Mat3) -> Option<Mat3> {
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    let fix = Mat3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, d));
    let r = u * fix * v_t;
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// Park-Martin: Procrustes rotation, then least-squares translation.
pub fn solve(pairs: &[&PairData]) -> Result<Pose, ClosedFormError> {
    let r = procrustes_rotation(pairs).ok_or(ClosedFormError::Degenerate("rotation axes"))?;
    let t = solve_translation(pairs, &r, 0.0).ok_or(ClosedFormError::Degenerate("translation"))?;
    Ok(super::pose_from(&r, &t))
}
