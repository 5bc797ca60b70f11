//! Daniilidis (1999), "Hand-eye calibration using dual quaternions".
//!
//! A motion is the dual quaternion `q + eps q'`, `q' = 1/2 t q`. For screw-congruent A and B
//! (equal scalar parts), `A X = X B` is linear in `(q_X, q'_X)`:
//!
//! ```text
//! [ a - b    [a + b]x    0        0      ] [q_X ]
//! [ a'- b'   [a'+ b']x   a - b   [a + b]x ] [q'_X] = 0        (eq. 31, 6 x 8 per pair)
//! ```
//!
//! (`a`, `a'` the vector parts of A's real and dual quaternions). The solution lies in the
//! two-dimensional null space of the stacked matrix; `lambda_1, lambda_2` follow from
//! `|q_X| = 1` and `q_X . q'_X = 0` (eqs. 34-35).

use super::ClosedFormError;
use crate::closed_form::horaud::quat;
use crate::residual::PairData;
use lidarcal_core::{Pose, Vec3};
use nalgebra::{DMatrix, Quaternion, SMatrix, Translation3, UnitQuaternion, Vector4};

fn dual_parts(r: &lidarcal_core::Mat3, t: &Vec3) -> (Quaternion<f64>, Quaternion<f64>) {
    let q = quat(r);
    let tq = Quaternion::new(0.0, t.x, t.y, t.z);
    (q, tq * q * 0.5)
}

fn block(a: &Quaternion<f64>, b: &Quaternion<f64>) -> SMatrix<f64, 3, 4> {
    let d = a.imag() - b.imag();
    let s = lidarcal_core::so3::hat(&(a.imag() + b.imag()));
    let mut m = SMatrix::<f64, 3, 4>::zeros();
    m.fixed_view_mut::<3, 1>(0, 0).copy_from(&d);
    m.fixed_view_mut::<3, 3>(0, 1).copy_from(&s);
    m
}

/// Daniilidis' simultaneous solution of rotation and translation.
pub fn solve(pairs: &[&PairData]) -> Result<Pose, ClosedFormError> {
    // Accumulate the 8x8 normal matrix T^T T instead of the 6n x 8 stack.
    let mut n = SMatrix::<f64, 8, 8>::zeros();
    for p in pairs {
        let (a, a_d) = dual_parts(&p.ra, &p.ta);
        let (b, b_d) = dual_parts(&p.rb, &p.tb);
        let mut s = SMatrix::<f64, 6, 8>::zeros();
        s.fixed_view_mut::<3, 4>(0, 0).copy_from(&block(&a, &b));
        s.fixed_view_mut::<3, 4>(3, 0).copy_from(&block(&a_d, &b_d));
        s.fixed_view_mut::<3, 4>(3, 4).copy_from(&block(&a, &b));
        n += s.transpose() * s;
    }
    let eig = DMatrix::from_column_slice(8, 8, n.as_slice()).symmetric_eigen();
    let mut order: Vec<usize> = (0..8).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let lmax = eig.eigenvalues[order[7]].max(1e-300);
    if eig.eigenvalues[order[2]] < 1e-12 * lmax {
        return Err(ClosedFormError::Degenerate(
            "rotation axes (null space above 2)",
        ));
    }
    let col = |k: usize| -> (Vector4<f64>, Vector4<f64>) {
        let c = eig.eigenvectors.column(order[k]);
        (
            Vector4::new(c[0], c[1], c[2], c[3]),
            Vector4::new(c[4], c[5], c[6], c[7]),
        )
    };
    let ((u1, v1), (u2, v2)) = (col(0), col(1));
    let (lambda1, lambda2) = null_space_coefficients(&u1, &v1, &u2, &v2)
        .ok_or(ClosedFormError::Degenerate("dual quaternion constraints"))?;
    let q = u1 * lambda1 + u2 * lambda2;
    let q_d = v1 * lambda1 + v2 * lambda2;
    let qr = Quaternion::new(q[0], q[1], q[2], q[3]);
    let qd = Quaternion::new(q_d[0], q_d[1], q_d[2], q_d[3]);
    // t = 2 q' q*
    let t = (qd * qr.conjugate() * 2.0).imag();
    Ok(Pose::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_quaternion(qr),
    ))
}

/// Solve `s^2 u1.v1 + s (u1.v2 + u2.v1) + u2.v2 = 0` for `s = lambda1 / lambda2`, keep the
/// root with the larger `|lambda1 u1 + lambda2 u2|`, then scale to a unit real part.
fn null_space_coefficients(
    u1: &Vector4<f64>,
    v1: &Vector4<f64>,
    u2: &Vector4<f64>,
    v2: &Vector4<f64>,
) -> Option<(f64, f64)> {
    let (a, b, c) = (u1.dot(v1), u1.dot(v2) + u2.dot(v1), u2.dot(v2));
    let norm_sq = |s: f64| s * s * u1.dot(u1) + 2.0 * s * u1.dot(u2) + u2.dot(u2);
    let candidates: Vec<f64> = if a.abs() < 1e-12 * (b.abs() + c.abs()).max(1e-300) {
        if b.abs() < 1e-300 {
            // Both v's orthogonal to u's already: any combination works; pick u1.
            return Some((1.0 / u1.norm(), 0.0));
        }
        vec![-c / b]
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        vec![(-b + sq) / (2.0 * a), (-b - sq) / (2.0 * a)]
    };
    let s = candidates
        .into_iter()
        .max_by(|x, y| norm_sq(*x).total_cmp(&norm_sq(*y)))?;
    let val = norm_sq(s);
    if !(val > 0.0) {
        // lambda2 = 0: the solution is u1 itself
        return Some((1.0 / u1.norm(), 0.0));
    }
    let lambda2 = 1.0 / val.sqrt();
    Some((s * lambda2, lambda2))
}
