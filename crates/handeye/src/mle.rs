//! Weighted maximum likelihood on SE(3) by Levenberg-Marquardt.
//!
//! Minimises `sum_i rho(r_i(X)^T W_i r_i(X))` over `X = a_from_b`, with `r_i` the pair
//! residual of [`crate::residual`], `W_i` the inverse of its propagated covariance
//! (`J_a S_a J_a^T + J_b S_b J_b^T`, the seed's weighted estimate) and `rho` a robust kernel.
//! Updates are right perturbations `X <- X Exp(P y)`: `P` spans the directions being
//! estimated (all six, or only the observable ones, see [`crate::observability`]), so that the
//! others stay where they started.

use crate::params::Kernel;
pub use crate::params::LmParams;
use crate::residual::{residual, residual_and_jacobian, PairData, XData};
use lidarcal_core::{se3, Mat3, Mat6, Pose, Vec3, Vec6};
use nalgebra::{DMatrix, DVector};

/// What [`refine`] found.
#[derive(Clone, Debug)]
pub struct LmOutcome {
    /// The estimate.
    pub a_from_b: Pose,
    /// `sum_i w_i J_i^T W_i J_i` at the estimate, all six directions (kernel weights included).
    pub information: Mat6,
    /// Final cost.
    pub cost: f64,
    /// Iterations run.
    pub iterations: usize,
    /// True when the step tolerance was reached.
    pub converged: bool,
}

/// Total robust cost at `x`.
pub fn cost(pairs: &[&PairData], weights: &[Mat6], x: &Pose, kernel: Kernel) -> f64 {
    let xd = XData::new(x);
    pairs
        .iter()
        .zip(weights)
        .map(|(p, w)| kernel.cost(mahalanobis_sq(&residual(p, &xd), w)))
        .sum()
}

/// `r^T W r`.
pub fn mahalanobis_sq(r: &Vec6, w: &Mat6) -> f64 {
    (w * r).dot(r)
}

/// Gauss-Newton normal equations at `x`: `(H, g)` with `H = sum w J^T W J`, `g = sum w J^T W r`.
///
/// Uses the block structure of the Jacobian (`dr_r/d(d_rho) = 0`, see [`crate::residual`]):
/// `J = [[A, B], [0, C]]`, which halves the work of a dense 6x6 sandwich.
pub fn normal_equations(
    pairs: &[&PairData],
    weights: &[Mat6],
    x: &Pose,
    kernel: Kernel,
) -> (Mat6, Vec6) {
    let xd = XData::new(x);
    let mut h = Mat6::zeros();
    let mut g = Vec6::zeros();
    for (p, w) in pairs.iter().zip(weights) {
        let (r, j) = residual_and_jacobian(p, &xd);
        let wr = w * r;
        let k = kernel.weight(wr.dot(&r));
        let a: Mat3 = j.fixed_view::<3, 3>(0, 0).into();
        let b: Mat3 = j.fixed_view::<3, 3>(0, 3).into();
        let c: Mat3 = j.fixed_view::<3, 3>(3, 3).into();
        let w11: Mat3 = w.fixed_view::<3, 3>(0, 0).into();
        let w12: Mat3 = w.fixed_view::<3, 3>(0, 3).into();
        let w22: Mat3 = w.fixed_view::<3, 3>(3, 3).into();
        let m0 = w11 * a;
        let m1 = w11 * b + w12 * c;
        let n1 = w12.transpose() * b + w22 * c;
        let h_rr = a.transpose() * m0;
        let h_rt = a.transpose() * m1;
        let h_tt = b.transpose() * m1 + c.transpose() * n1;
        let (wr_t, wr_r): (Vec3, Vec3) =
            (wr.fixed_rows::<3>(0).into(), wr.fixed_rows::<3>(3).into());
        let g_r = a.transpose() * wr_t;
        let g_t = b.transpose() * wr_t + c.transpose() * wr_r;
        let mut hp = Mat6::zeros();
        hp.fixed_view_mut::<3, 3>(0, 0).copy_from(&h_rr);
        hp.fixed_view_mut::<3, 3>(0, 3).copy_from(&h_rt);
        hp.fixed_view_mut::<3, 3>(3, 0).copy_from(&h_rt.transpose());
        hp.fixed_view_mut::<3, 3>(3, 3).copy_from(&h_tt);
        h += hp * k;
        g += Vec6::new(g_r.x, g_r.y, g_r.z, g_t.x, g_t.y, g_t.z) * k;
    }
    (h, g)
}

/// The dense reference of [`normal_equations`] (for tests).
pub fn normal_equations_dense(
    pairs: &[&PairData],
    weights: &[Mat6],
    x: &Pose,
    kernel: Kernel,
) -> (Mat6, Vec6) {
    let xd = XData::new(x);
    let mut h = Mat6::zeros();
    let mut g = Vec6::zeros();
    for (p, w) in pairs.iter().zip(weights) {
        let (r, j) = residual_and_jacobian(p, &xd);
        let wr = w * r;
        let k = kernel.weight(wr.dot(&r));
        let jtw = j.transpose() * w;
        h += jtw * j * k;
        g += jtw * r * k;
    }
    (h, g)
}

/// Levenberg-Marquardt from `start`, updating only along the columns of `basis` (6 x k).
pub fn refine(
    pairs: &[&PairData],
    weights: &[Mat6],
    start: &Pose,
    basis: &DMatrix<f64>,
    kernel: Kernel,
    params: &LmParams,
) -> LmOutcome {
    let mut x = *start;
    let mut current = cost(pairs, weights, &x, kernel);
    let mut lambda = params.initial_lambda;
    let mut converged = false;
    let mut iterations = 0;
    let mut last_h: Option<Mat6> = None;
    while iterations < params.max_iterations {
        iterations += 1;
        let (h, g) = normal_equations(pairs, weights, &x, kernel);
        last_h = Some(h);
        let hy = basis.transpose() * DMatrix::from_column_slice(6, 6, h.as_slice()) * basis;
        let gy = basis.transpose() * DVector::from_column_slice(g.as_slice());
        let mut improved = false;
        for _ in 0..12 {
            let mut damped = hy.clone();
            for d in 0..damped.nrows() {
                damped[(d, d)] += lambda * hy[(d, d)];
            }
            let step = truncated_solve(&damped, &(-&gy), params.truncation);
            let delta = Vec6::from_column_slice((basis * &step).as_slice());
            if delta.norm() < params.step_tolerance {
                // The step is below the tolerance: at the minimum to numerical precision.
                converged = true;
                improved = true;
                break;
            }
            let candidate = x * se3::exp(&delta);
            let c = cost(pairs, weights, &candidate, kernel);
            if c <= current {
                x = candidate;
                last_h = None;
                let decrease = current - c;
                current = c;
                lambda = (lambda * 0.1).max(1e-12);
                improved = true;
                if decrease <= 1e-10 * current.max(1e-300) {
                    converged = true;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved || converged {
            // No decrease possible from here: at a minimum to numerical precision.
            converged = true;
            break;
        }
    }
    let information = last_h.unwrap_or_else(|| normal_equations(pairs, weights, &x, kernel).0);
    LmOutcome {
        a_from_b: x,
        information,
        cost: current,
        iterations,
        converged,
    }
}

/// `A^+ b` for symmetric `A`, ignoring eigen-directions below `rel` of the largest eigenvalue.
fn truncated_solve(a: &DMatrix<f64>, b: &DVector<f64>, rel: f64) -> DVector<f64> {
    let eig = a.clone().symmetric_eigen();
    let max = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(*v));
    let mut x = DVector::zeros(b.len());
    for k in 0..eig.eigenvalues.len() {
        let l = eig.eigenvalues[k];
        if l > rel * max && l > 0.0 {
            let v = eig.eigenvectors.column(k);
            x += v * (v.dot(b) / l);
        }
    }
    x
}

/// The full 6-dimensional basis.
pub fn full_basis() -> DMatrix<f64> {
    DMatrix::identity(6, 6)
}
