//! Horaud & Dornaika (1995), "Hand-eye calibration": the rotation as the unit quaternion
//! minimising `sum |q_A q_X - q_X q_B|^2 = q_X^T (sum Q_i^T Q_i) q_X` with
//! `Q_i = L(q_A) - R(q_B)` (left and right quaternion-product matrices), i.e. the
//! eigenvector of the smallest eigenvalue. Translation follows by least squares.

use super::{translation::solve_translation, ClosedFormError};
use crate::residual::PairData;
use lidarcal_core::Pose;
use nalgebra::{Matrix4, Quaternion, Rotation3, UnitQuaternion};

/// Quaternion of a rotation matrix with `w >= 0`.
pub(crate) fn quat(r: &lidarcal_core::Mat3) -> Quaternion<f64> {
    let q =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r)).into_inner();
    if q.w < 0.0 {
        -q
    } else {
        q
    }
}

/// `L(p)` with `p q = L(p) q`, order (w, x, y, z).
pub(crate) fn left_matrix(p: &Quaternion<f64>) -> Matrix4<f64> {
    let (w, x, y, z) = (p.w, p.i, p.j, p.k);
    Matrix4::new(w, -x, -y, -z, x, w, -z, y, y, z, w, -x, z, -y, x, w)
}

/// `R(p)` with `q p = R(p) q`, order (w, x, y, z).
pub(crate) fn right_matrix(p: &Quaternion<f64>) -> Matrix4<f64> {
    let (w, x, y, z) = (p.w, p.i, p.j, p.k);
    Matrix4::new(w, -x, -y, -z, x, w, z, -y, y, -z, w, x, z, y, -x, w)
}

/// Horaud-Dornaika rotation then translation.
pub fn solve(pairs: &[&PairData]) -> Result<Pose, ClosedFormError> {
    let mut m = Matrix4::zeros();
    for p in pairs {
        let q = left_matrix(&quat(&p.ra)) - right_matrix(&quat(&p.rb));
        m += q.transpose() * q;
    }
    let eig = m.symmetric_eigen();
    let (k, min) = eig.eigenvalues.argmin();
    let second = eig
        .eigenvalues
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != k)
        .map(|(_, v)| *v)
        .fold(f64::INFINITY, f64::min);
    if !(second > 1e-12 * eig.eigenvalues.max().max(1e-300)) || !min.is_finite() {
        return Err(ClosedFormError::Degenerate("rotation axes"));
    }
    let v = eig.eigenvectors.column(k);
    let q = UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]));
    let r = q.to_rotation_matrix().into_inner();
    let t = solve_translation(pairs, &r, 0.0).ok_or(ClosedFormError::Degenerate("translation"))?;
    Ok(super::pose_from(&r, &t))
}
