//! Shiu & Ahmad (1989), "Calibration of wrist-mounted robotic sensors by solving homogeneous
//! transform equations of the form AX = XB".
//!
//! Every rotation taking B's axis `k_B` onto A's axis `k_A` solves one pair's rotation
//! equation: `R_X = Rot(k_A, beta_i) R_0i`, with `R_0i` the smallest rotation from `k_B` to
//! `k_A` and `beta_i` free. Writing `Rot(k, beta) = k k^T + cos(beta) (I - k k^T)
//! + sin(beta) [k]x`, equating the expressions of consecutive pairs `i`, `i+1` gives nine
//! equations linear in `(cos beta_i, sin beta_i, cos beta_i+1, sin beta_i+1)` (their eq. 19).
//! The stacked least-squares problem is block tridiagonal in the `2N` unknowns and is solved
//! in O(N) by block elimination; each pair then yields a rotation, and their mean is `R_X`.
//!
//! Translation follows by least squares.

use super::{translation::solve_translation, ClosedFormError};
use crate::residual::PairData;
use lidarcal_core::{so3, Mat3, Vec3};
use nalgebra::{Matrix2, Rotation3, SMatrix, UnitQuaternion, Vector2};

type M92 = SMatrix<f64, 9, 2>;
type V9 = SMatrix<f64, 9, 1>;

struct AxisPair {
    k: Vec3,
    r0: Mat3,
}

fn flat(m: &Mat3) -> V9 {
    V9::from_column_slice(m.as_slice())
}

/// The smallest rotation taking unit vector `from` onto unit vector `to`.
fn rotation_between(from: &Vec3, to: &Vec3) -> Mat3 {
    let axis = from.cross(to);
    let angle = axis.norm().atan2(from.dot(to));
    if axis.norm() < 1e-15 {
        if from.dot(to) > 0.0 {
            return Mat3::identity();
        }
        let perp = if from.x.abs() < 0.9 {
            Vec3::x()
        } else {
            Vec3::y()
        };
        let a = from.cross(&perp).normalize() * std::f64::consts::PI;
        return so3::exp(&a).to_rotation_matrix().into_inner();
    }
    so3::exp(&(axis.normalize() * angle))
        .to_rotation_matrix()
        .into_inner()
}

impl AxisPair {
    fn new(p: &PairData) -> Option<Self> {
        let (ka, kb) = (so3::log_matrix(&p.ra), so3::log_matrix(&p.rb));
        if ka.norm() < 1e-12 || kb.norm() < 1e-12 {
            return None;
        }
        let (ka, kb) = (ka.normalize(), kb.normalize());
        Some(Self {
            k: ka,
            r0: rotation_between(&kb, &ka),
        })
    }

    /// `Rot(k, beta) R_0 = K + c C + s S`: returns (K, [C S]).
    fn parts(&self) -> (V9, M92) {
        let kk = self.k * self.k.transpose();
        let base = flat(&(kk * self.r0));
        let c = flat(&((Mat3::identity() - kk) * self.r0));
        let s = flat(&(so3::hat(&self.k) * self.r0));
        let mut m = M92::zeros();
        m.set_column(0, &c);
        m.set_column(1, &s);
        (base, m)
    }

    fn rotation(&self, cs: &Vector2<f64>) -> Mat3 {
        let beta = cs.y.atan2(cs.x);
        so3::exp(&(self.k * beta)).to_rotation_matrix().into_inner() * self.r0
    }
}

/// Shiu-Ahmad rotation then translation.
pub fn solve(pairs: &[&PairData]) -> Result<lidarcal_core::Pose, ClosedFormError> {
    let axes: Vec<AxisPair> = pairs.iter().filter_map(|p| AxisPair::new(p)).collect();
    if axes.len() < 2 {
        return Err(ClosedFormError::Degenerate("fewer than two rotating pairs"));
    }
    let parts: Vec<(V9, M92)> = axes.iter().map(AxisPair::parts).collect();
    let x = solve_block_tridiagonal(&parts).ok_or(ClosedFormError::Degenerate("rotation axes"))?;
    let rotations: Vec<UnitQuaternion<f64>> = axes
        .iter()
        .zip(&x)
        .map(|(a, cs)| {
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(a.rotation(cs)))
        })
        .collect();
    let mean = so3::average(&rotations, None).ok_or(ClosedFormError::Degenerate("rotations"))?;
    let r = mean.to_rotation_matrix().into_inner();
    let t = solve_translation(pairs, &r, 0.0).ok_or(ClosedFormError::Degenerate("translation"))?;
    Ok(super::pose_from(&r, &t))
}

/// Least squares of `sum_i |M_i x_i - M_i+1 x_i+1 - (K_i+1 - K_i)|^2` over the 2-vectors
/// `x_i = (cos beta_i, sin beta_i)`: the normal equations are block tridiagonal (2x2 blocks),
/// solved by the block Thomas algorithm.
fn solve_block_tridiagonal(parts: &[(V9, M92)]) -> Option<Vec<Vector2<f64>>> {
    let n = parts.len();
    let mut diag = vec![Matrix2::zeros(); n];
    let mut upper = vec![Matrix2::zeros(); n.saturating_sub(1)];
    let mut rhs = vec![Vector2::zeros(); n];
    for i in 0..n - 1 {
        let (ki, mi) = &parts[i];
        let (kj, mj) = &parts[i + 1];
        let d = kj - ki; // mi xi - mj xj = d
        diag[i] += mi.transpose() * mi;
        diag[i + 1] += mj.transpose() * mj;
        upper[i] -= mi.transpose() * mj;
        rhs[i] += mi.transpose() * d;
        rhs[i + 1] -= mj.transpose() * d;
    }
    // Forward elimination.
    let mut c_prime = vec![Matrix2::zeros(); n.saturating_sub(1)];
    let mut d_prime = vec![Vector2::zeros(); n];
    let mut inv = diag[0].try_inverse()?;
    if n > 1 {
        c_prime[0] = inv * upper[0];
    }
    d_prime[0] = inv * rhs[0];
    for i in 1..n {
        let lower = upper[i - 1].transpose();
        let denom = diag[i] - lower * c_prime[i - 1];
        inv = denom.try_inverse()?;
        if i < n - 1 {
            c_prime[i] = inv * upper[i];
        }
        d_prime[i] = inv * (rhs[i] - lower * d_prime[i - 1]);
    }
    let mut x = d_prime;
    for i in (0..n - 1).rev() {
        x[i] = x[i] - c_prime[i] * x[i + 1];
    }
    x.iter()
        .all(|v| v.iter().all(|c| c.is_finite()))
        .then_some(x)
}
