//! Park & Martin (1994), "Robot sensor calibration: solving AX = XB on the Euclidean group".
//!
//! Rotation: the axes satisfy `alpha_i = R_X beta_i` with `alpha = Log(R_A)`,
//! `beta = Log(R_B)`; Park-Martin's `R_X = (M^T M)^-1/2 M^T`, `M = sum beta alpha^T` (eq. 11),
//! is the orthogonal Procrustes solution, computed here by SVD (Kabsch), which equals it
//! when `M` has full rank and stays defined (with the determinant fixed) when it does not.

use super::{translation::solve_translation, ClosedFormError};
use crate::residual::PairData;
use lidarcal_core::{so3, Mat3, Pose};

/// Rotation `R_X` minimising `sum w_i |alpha_i - R_X beta_i|^2`.
pub fn procrustes_rotation(pairs: &[&PairData]) -> Option<Mat3> {
    let mut h = Mat3::zeros();
    for p in pairs {
        h += so3::log_matrix(&p.ra) * so3::log_matrix(&p.rb).transpose();
    }
    so3::procrustes(&h)
}

/// Park-Martin: Procrustes rotation, then least-squares translation.
pub fn solve(pairs: &[&PairData]) -> Result<Pose, ClosedFormError> {
    let r = procrustes_rotation(pairs).ok_or(ClosedFormError::Degenerate("rotation axes"))?;
    let t = solve_translation(pairs, &r, 0.0).ok_or(ClosedFormError::Degenerate("translation"))?;
    Ok(super::pose_from(&r, &t))
}
