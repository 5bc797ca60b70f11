//! Weighted maximum likelihood on SE(3) by Levenberg-Marquardt (the workspace's solver,
//! [`lidarcal_core::solver`]).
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
use lidarcal_core::solver::{
    solve, Damping, LinearSolve, NormalEquations, Problem, SolverParams, Termination,
};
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
    /// Why the refinement stopped.
    pub termination: Termination,
    /// At a minimum: the step or decrease tolerance was reached, or no damped step could lower
    /// the cost ([`Termination::at_minimum`]); false when the iteration limit stopped it.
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

/// The weighted hand-eye problem on the subspace `basis` spans, for the workspace's solver.
struct HandEye<'a> {
    pairs: &'a [&'a PairData],
    weights: &'a [Mat6],
    basis: &'a DMatrix<f64>,
    kernel: Kernel,
    tolerance: f64,
    /// The full 6x6 normal matrix of the last linearisation (the information at the estimate
    /// when the solver ends there).
    last_h: Mat6,
}

impl Problem for HandEye<'_> {
    type State = Pose;
    type Error = std::convert::Infallible;

    fn normal_equations(&mut self, x: &Pose) -> Result<Option<NormalEquations>, Self::Error> {
        let (h, g) = normal_equations(self.pairs, self.weights, x, self.kernel);
        self.last_h = h;
        let hy =
            self.basis.transpose() * DMatrix::from_column_slice(6, 6, h.as_slice()) * self.basis;
        let gy = self.basis.transpose() * DVector::from_column_slice(g.as_slice());
        Ok(Some((hy, gy)))
    }

    fn cost(&mut self, x: &Pose) -> f64 {
        cost(self.pairs, self.weights, x, self.kernel)
    }

    fn retract(&self, x: &Pose, step: &DVector<f64>) -> Pose {
        x * se3::exp(&self.delta(step))
    }

    fn is_small(&self, step: &DVector<f64>) -> bool {
        self.delta(step).norm() < self.tolerance
    }
}

impl HandEye<'_> {
    /// A step in the subspace's coordinates as a 6-vector.
    fn delta(&self, step: &DVector<f64>) -> Vec6 {
        Vec6::from_column_slice((self.basis * step).as_slice())
    }
}

/// Damped steps tried per iteration (damping x10 each) before the cost is taken to be at its
/// minimum: the twelfth is 1e11 times more damped than the first, a steepest-descent step.
const LM_TRIES: usize = 12;

/// A step lowering the cost by less than this fraction of it ends the refinement (the
/// estimate moves by far less than its standard deviation).
const LM_RELATIVE_DECREASE: f64 = 1e-10;

/// Levenberg-Marquardt from `start`, updating only along the columns of `basis` (6 x k).
pub fn refine(
    pairs: &[&PairData],
    weights: &[Mat6],
    start: &Pose,
    basis: &DMatrix<f64>,
    kernel: Kernel,
    params: &LmParams,
) -> LmOutcome {
    let mut problem = HandEye {
        pairs,
        weights,
        basis,
        kernel,
        tolerance: params.step_tolerance,
        last_h: Mat6::zeros(),
    };
    let solver = SolverParams {
        max_iterations: params.max_iterations,
        damping: Damping::LevenbergMarquardt {
            initial_lambda: params.initial_lambda,
            max_tries: LM_TRIES,
            relative_decrease: LM_RELATIVE_DECREASE,
            take_small_step: false,
        },
        linear: LinearSolve::Truncated(params.truncation),
    };
    let Ok(out) = solve(&mut problem, *start, &solver);
    let information = if out.normal_equations.is_some() {
        problem.last_h
    } else {
        normal_equations(pairs, weights, &out.state, kernel).0
    };
    LmOutcome {
        a_from_b: out.state,
        information,
        cost: out.cost,
        iterations: out.iterations,
        termination: out.termination,
        converged: out.termination.at_minimum(),
    }
}

/// The full 6-dimensional basis.
pub fn full_basis() -> DMatrix<f64> {
    DMatrix::identity(6, 6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::MotionPair;

    /// The block-structured normal equations equal the dense `J^T W J` sandwich, with and
    /// without the robust kernel (some residuals beyond the Huber threshold).
    #[test]
    fn fast_normal_equations_equal_the_dense_ones() {
        let x = se3::exp(&Vec6::new(0.3, -0.2, 0.5, 0.4, -0.1, 0.8));
        let data: Vec<PairData> = (0..12)
            .map(|k| {
                let f = k as f64;
                let a = se3::exp(&Vec6::new(0.5 - 0.1 * f, 0.2, 0.1 * f, 0.3, -0.2 * f, 0.7));
                let noise = se3::exp(&(Vec6::new(1.0, -2.0, 0.5, 0.3, 0.2, -0.4) * 0.01 * f));
                PairData::new(&MotionPair {
                    t0_s: f,
                    t1_s: f + 1.0,
                    a_motion: a,
                    b_motion: x.inverse() * a * x * noise,
                    a_covariance: None,
                    b_covariance: None,
                    a_drift_covariance: None,
                    b_drift_covariance: None,
                    b_rate: None,
                    b_rate_noise_gain: None,
                })
            })
            .collect();
        let refs: Vec<&PairData> = data.iter().collect();
        let w: Vec<Mat6> = (0..refs.len())
            .map(|k| {
                let d = Vec6::new(1e4, 2e4, 3e4, 1e5, 2e5, 3e5) * (1.0 + k as f64);
                let mut m = Mat6::from_diagonal(&d);
                m[(0, 4)] = 1e3;
                m[(4, 0)] = 1e3;
                m
            })
            .collect();
        for kernel in [Kernel::None, Kernel::Huber(4.1)] {
            let (h, g) = normal_equations(&refs, &w, &x, kernel);
            let (hd, gd) = normal_equations_dense(&refs, &w, &x, kernel);
            assert!((h - hd).norm() <= 1e-12 * hd.norm(), "{kernel:?}");
            assert!(
                (g - gd).norm() <= 1e-12 * gd.norm().max(1e-300),
                "{kernel:?}"
            );
        }
        // The kernel did down-weight some pairs (the test exercises both branches).
        let s: Vec<f64> = refs
            .iter()
            .zip(&w)
            .map(|(p, w)| mahalanobis_sq(&residual(p, &XData::new(&x)), w))
            .collect();
        assert!(s.iter().any(|&v| v > 4.1 * 4.1) && s.iter().any(|&v| v < 4.1 * 4.1));
    }
}
