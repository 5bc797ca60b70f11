//! Tsai & Lenz (1989), "A new technique for fully autonomous and efficient 3D robotics
//! hand/eye calibration".
//!
//! With the modified Rodrigues vectors `P = 2 sin(theta/2) n` of A and B, the rotation's
//! `P'_X = tan(theta_X/2) n_X` solves `[P_A + P_B]x P'_X = P_B - P_A` (their eq. 12, written
//! for `A X = X B`), stacked over all pairs in least squares; then
//! `P_X = 2 P'_X / sqrt(1 + |P'_X|^2)`. Translation follows by least squares.

use super::{translation::solve_translation, ClosedFormError};
use crate::residual::PairData;
use lidarcal_core::{so3, Mat3, Pose, Vec3};

fn modified_rodrigues(r: &Mat3) -> Vec3 {
    let phi = so3::log_matrix(r);
    let theta = phi.norm();
    if theta < 1e-12 {
        return phi;
    }
    phi * (2.0 * (0.5 * theta).sin() / theta)
}

/// Tsai-Lenz rotation then translation.
pub fn solve(pairs: &[&PairData]) -> Result<Pose, ClosedFormError> {
    let mut n = Mat3::zeros();
    let mut b = Vec3::zeros();
    for p in pairs {
        let (pa, pb) = (modified_rodrigues(&p.ra), modified_rodrigues(&p.rb));
        let s = so3::hat(&(pa + pb));
        n += s.transpose() * s;
        b += s.transpose() * (pb - pa);
    }
    let k = n
        .cholesky()
        .ok_or(ClosedFormError::Degenerate("rotation axes"))?
        .solve(&b);
    let p_x = k * (2.0 / (1.0 + k.norm_squared()).sqrt());
    // P = 2 sin(theta/2) n  =>  theta = 2 asin(|P| / 2)
    let len = p_x.norm();
    let r = if len < 1e-15 {
        Mat3::identity()
    } else {
        let theta = 2.0 * (0.5 * len).min(1.0).asin();
        so3::exp(&(p_x * (theta / len)))
            .to_rotation_matrix()
            .into_inner()
    };
    let t = solve_translation(pairs, &r, 0.0).ok_or(ClosedFormError::Degenerate("translation"))?;
    Ok(super::pose_from(&r, &t))
}
