//! SO(3): exponential, logarithm, hat/vee, Jacobians, interpolation and averaging.
//!
//! Rotations are [`UnitQuaternion<f64>`]; tangents are rotation vectors `phi = theta * axis`
//! [rad]. Perturbations are on the right: `R (+) phi = R * Exp(phi)` (see [`super`]).
//! The logarithm is computed from the quaternion with `atan2`, which stays accurate near the
//! identity and near a half turn.

use super::{Mat3, Vec3};
use nalgebra::{Quaternion, UnitQuaternion};

/// Below this angle [rad] the closed forms are replaced by their Taylor series.
const SMALL_ANGLE_RAD: f64 = 1e-5;

/// `[v]x`, the skew-symmetric matrix with `[v]x w = v x w`.
pub fn hat(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Inverse of [`hat`]: the vector of a skew-symmetric matrix (its antisymmetric part).
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5
}

/// `Exp(phi)`: the rotation of `|phi|` rad about `phi / |phi|`.
pub fn exp(phi: &Vec3) -> UnitQuaternion<f64> {
    let theta = phi.norm();
    let half = 0.5 * theta;
    let (w, k) = if theta < SMALL_ANGLE_RAD {
        // sin(x/2)/x = 1/2 - x^2/48 + ...
        (1.0 - theta * theta / 8.0, 0.5 - theta * theta / 48.0)
    } else {
        (half.cos(), half.sin() / theta)
    };
    UnitQuaternion::new_normalize(Quaternion::new(w, k * phi.x, k * phi.y, k * phi.z))
}

/// `Log(R)`: the rotation vector with angle in `[0, pi]`.
pub fn log(q: &UnitQuaternion<f64>) -> Vec3 {
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    if n < 1e-10 {
        // theta = 2 atan(n / w) ~= 2 n / w (1 - n^2 / (3 w^2))
        return v * (2.0 / w) * (1.0 - n * n / (3.0 * w * w));
    }
    v * (2.0 * n.atan2(w) / n)
}

/// `Log(R)` of a rotation matrix: the same as [`log`] of its quaternion (tested to 1e-12).
///
/// From the antisymmetric part (`|vee(R)| = sin(theta)`) and the trace (`cos(theta)`), which
/// is accurate up to about 170 deg and cheap; beyond, through the quaternion, which stays
/// accurate up to a half turn.
pub fn log_matrix(r: &Mat3) -> Vec3 {
    let v = vee(r);
    let c = 0.5 * (r.trace() - 1.0);
    if c > -0.98 {
        let s = v.norm();
        if s < 1e-4 && c > 0.0 {
            // theta / sin(theta) = 1 + s^2/6 + 3 s^4/40 + O(s^6)
            let s2 = s * s;
            return v * (1.0 + s2 / 6.0 + 3.0 * s2 * s2 / 40.0);
        }
        return v * (s.atan2(c) / s);
    }
    let rot = nalgebra::Rotation3::from_matrix_unchecked(*r);
    log(&UnitQuaternion::from_rotation_matrix(&rot))
}

/// The rotation `R` maximising `tr(R^T H)` (orthogonal Procrustes, Kabsch): with
/// `H = sum_i alpha_i beta_i^T`, the `R` minimising `sum_i |alpha_i - R beta_i|^2`. By SVD,
/// the determinant fixed to +1; `None` when the SVD fails or gives non-finite values.
pub fn procrustes(h: &Mat3) -> Option<Mat3> {
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    let fix = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, d));
    let r = u * fix * v_t;
    r.iter().all(|v| v.is_finite()).then_some(r)
}

/// Left Jacobian `J_l(phi)`: `Exp(phi + d) ~= Exp(J_l(phi) d) Exp(phi)`.
pub fn left_jacobian(phi: &Vec3) -> Mat3 {
    let theta = phi.norm();
    let k = hat(phi);
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        (
            0.5 - theta * theta / 24.0,
            1.0 / 6.0 - theta * theta / 120.0,
        )
    } else {
        let t2 = theta * theta;
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    };
    Mat3::identity() + k * a + k * k * b
}

/// Right Jacobian `J_r(phi) = J_l(-phi)`: `Exp(phi + d) ~= Exp(phi) Exp(J_r(phi) d)`.
pub fn right_jacobian(phi: &Vec3) -> Mat3 {
    left_jacobian(&-phi)
}

/// Inverse of the left Jacobian, finite up to and including a half turn.
pub fn left_jacobian_inverse(phi: &Vec3) -> Mat3 {
    let theta = phi.norm();
    let k = hat(phi);
    let c = if theta < 0.02 {
        // Series to theta^4; the next term (theta^6 / 1209600) is below 1e-16 here.
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        // 1/theta^2 - (1 + cos)/(2 theta sin) = 1/theta^2 - cot(theta/2)/(2 theta)
        let half = 0.5 * theta;
        1.0 / (theta * theta) - half.cos() / (half.sin() * 2.0 * theta)
    };
    Mat3::identity() - k * 0.5 + k * k * c
}

/// Inverse of the right Jacobian.
pub fn right_jacobian_inverse(phi: &Vec3) -> Mat3 {
    left_jacobian_inverse(&-phi)
}

/// Geodesic interpolation `a Exp(s Log(a^-1 b))`, `s` in `[0, 1]`.
pub fn interpolate(
    a: &UnitQuaternion<f64>,
    b: &UnitQuaternion<f64>,
    s: f64,
) -> UnitQuaternion<f64> {
    a * exp(&(log(&(a.inverse() * b)) * s))
}

/// Karcher (geodesic) mean of rotations, weights optional (equal when `None`).
///
/// Returns `None` for an empty set. Converges in a few iterations for rotations within a
/// hemisphere of each other.
pub fn average(
    rotations: &[UnitQuaternion<f64>],
    weights: Option<&[f64]>,
) -> Option<UnitQuaternion<f64>> {
    let first = rotations.first()?;
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let total: f64 = (0..rotations.len()).map(w).sum();
    if total <= 0.0 {
        return None;
    }
    let mut mean = *first;
    for _ in 0..20 {
        let step: Vec3 = rotations
            .iter()
            .enumerate()
            .map(|(i, r)| log(&(mean.inverse() * r)) * w(i))
            .sum::<Vec3>()
            / total;
        mean *= exp(&step);
        if step.norm() < 1e-13 {
            break;
        }
    }
    Some(mean)
}
