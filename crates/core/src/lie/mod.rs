//! Lie groups SO(3) and SE(3) on nalgebra.
//!
//! # The one convention
//!
//! * A pose is an [`nalgebra::Isometry3<f64>`] named `a_from_b`: it maps points expressed in
//!   frame `b` into frame `a`, `p_a = R p_b + t`, and `a_from_c = a_from_b * b_from_c`.
//! * A tangent vector of SE(3) is `xi = [rho; phi]`: **translation first, rotation second**
//!   (`x y z rx ry rz`), the order of ROS covariance matrices, so that covariance files and
//!   `result.json` need no reordering.
//! * Perturbations are on the **right**, in the local (body) frame:
//!   `T (+) xi = T * Exp(xi)`, and `R (+) phi = R * Exp(phi)`. Every covariance in lidarcal
//!   is the covariance of such a right perturbation.
//! * `Exp([rho; phi]) = (Exp(phi), J_l(phi) rho)`: the true group exponential, so that
//!   `se3::exp(&Vec6::new(0,0,0, 1,0,0))` is a rotation of exactly 1 rad about x with zero
//!   translation, and `se3::exp(&Vec6::new(1,0,0, 0,0,0))` is a translation of 1 m along x.
//!   Both are pinned by tests.
//! * Adjoint: `T Exp(xi) T^-1 = Exp(Ad_T xi)`, `Ad_T = [[R, [t]x R], [0, R]]`.
//! * Left Jacobian: `Exp(xi + d) ~= Exp(J_l(xi) d) Exp(xi)`; right Jacobian:
//!   `Exp(xi + d) ~= Exp(xi) Exp(J_r(xi) d)`, `J_r(xi) = J_l(-xi)`.

pub mod se3;
pub mod so3;

/// 3-vector of f64.
pub type Vec3 = nalgebra::Vector3<f64>;
/// 6-vector of f64 (an SE(3) tangent, `[rho; phi]`).
pub type Vec6 = nalgebra::Vector6<f64>;
/// 3x3 matrix of f64.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// 6x6 matrix of f64.
pub type Mat6 = nalgebra::Matrix6<f64>;
/// 7-vector of f64: an SE(3) tangent and a clock offset, `[rho; phi; dt]`.
pub type Vec7 = nalgebra::SVector<f64, 7>;
/// 7x7 matrix of f64 (covariance of an extrinsic and a clock offset).
pub type Mat7 = nalgebra::SMatrix<f64, 7, 7>;
/// A rigid transform `a_from_b`.
pub type Pose = nalgebra::Isometry3<f64>;

#[cfg(test)]
mod tests;
