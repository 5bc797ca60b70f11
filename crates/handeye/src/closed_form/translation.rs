//! The translation step shared by the two-stage closed forms (Tsai-Lenz, Park-Martin,
//! Horaud-Dornaika, Shiu-Ahmad): with the rotation fixed, `(R_A - I) t_X = R_X t_B - t_A`
//! is linear in `t_X` and is solved in the least-squares sense.

use crate::residual::PairData;
use lidarcal_core::{Mat3, Vec3};

/// Least-squares `t_X` for a fixed rotation `r_x`.
///
/// `ridge` (dimensionless, relative to the largest eigenvalue of the normal matrix) damps
/// directions the motion does not determine towards zero; 0 gives plain least squares.
/// Returns `None` when the normal matrix is singular and `ridge` is 0.
pub fn solve_translation(pairs: &[&PairData], r_x: &Mat3, ridge: f64) -> Option<Vec3> {
    let mut n = Mat3::zeros();
    let mut b = Vec3::zeros();
    for p in pairs {
        let m = p.ra - Mat3::identity();
        n += m.transpose() * m;
        b += m.transpose() * (r_x * p.tb - p.ta);
    }
    let eig = n.symmetric_eigen();
    let lambda_max = eig.eigenvalues.max();
    if !(lambda_max > 0.0) {
        return None;
    }
    let damp = ridge * lambda_max;
    let mut t = Vec3::zeros();
    for k in 0..3 {
        let lambda = eig.eigenvalues[k] + damp;
        if lambda <= 1e-14 * lambda_max {
            if ridge == 0.0 {
                return None;
            }
            continue;
        }
        let v = eig.eigenvectors.column(k);
        t += v * (v.dot(&b) / lambda);
    }
    Some(t)
}
