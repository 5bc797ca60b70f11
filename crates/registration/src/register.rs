//! Registration (Gauss-Newton on the workspace's solver, [`lidarcal_core::solver`]) and its
//! result with covariance.
//!
//! Each iteration: transform the source by the current `target_from_source`, associate every
//! source point with its nearest target point within `max_correspondence_m`, linearise the
//! chosen [`Factor`], reduce with the robust [`Kernel`]'s weights, solve for the right
//! perturbation, update. The covariance of the result is the inverse of the information
//! (the Gauss-Newton Hessian) scaled by the residual noise `chi2 / (dof - 6)`, times
//! `covariance_inflation` for what the Hessian misses (correlated correspondences).

use crate::covariances;
use crate::factor::Factor;
use crate::index::KdIndex;
use crate::reduction::Normal;
use crate::target::{Element, KernelOn, Linearization, Target};
use lidarcal_core::solver::{
    solve, Damping, LinearSolve, NormalEquations, Problem, SolverParams, Termination,
};
use lidarcal_core::{covariance_from_information, se3, Kernel, Mat3, Mat6, Pose, Vec3, Vec6};
use nalgebra::{DMatrix, DVector};

/// A cloud ready to register: points, kd-tree, covariances and normals.
pub struct PreparedCloud {
    /// Points [m].
    pub points: Vec<Vec3>,
    /// Regularised GICP covariances.
    pub covs: Vec<Mat3>,
    /// Unit normals (zero where undefined).
    pub normals: Vec<Vec3>,
    /// Nearest-neighbour index over `points`.
    pub index: KdIndex,
}

impl PreparedCloud {
    /// Index `points` and estimate covariances from `k_neighbors` neighbours.
    pub fn new(points: Vec<Vec3>, k_neighbors: usize) -> Self {
        let index = KdIndex::new(&points);
        let (covs, normals) = covariances::estimate(&points, &index, k_neighbors);
        Self {
            points,
            covs,
            normals,
            index,
        }
    }

    /// Every `stride`-th of `points`, with covariances from `k_neighbors` neighbours among all
    /// of them (see [`covariances::estimate_at`]): a dense cloud's surface shapes at a sparse
    /// cloud's cost of registration.
    pub fn thinned(points: &[Vec3], stride: usize, k_neighbors: usize) -> Self {
        let all = KdIndex::new(points);
        let kept: Vec<Vec3> = points.iter().step_by(stride.max(1)).copied().collect();
        let (covs, normals) = covariances::estimate_at(&kept, points, &all, k_neighbors);
        Self {
            index: KdIndex::new(&kept),
            points: kept,
            covs,
            normals,
        }
    }
}

/// Parameters of [`register`].
#[derive(Clone, Debug, PartialEq)]
pub struct RegistrationParams {
    /// The residual.
    pub factor: Factor,
    /// The robust kernel (on the weighted squared residual).
    pub kernel: Kernel,
    /// Correspondences farther than this are ignored [m].
    pub max_correspondence_m: f64,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Converged when the rotation step is below this [rad] ...
    pub rotation_tol_rad: f64,
    /// ... and the translation step below this [m].
    pub translation_tol_m: f64,
    /// Reduce in parallel on the rayon pool (the result equals the serial one up to rounding).
    pub parallel: bool,
    /// Multiplier of the Hessian-based covariance for what it misses.
    pub covariance_inflation: f64,
    /// Fewer correspondences than this is an error.
    pub min_correspondences: usize,
}

impl Default for RegistrationParams {
    fn default() -> Self {
        Self {
            factor: Factor::Gicp,
            kernel: Kernel::None,
            max_correspondence_m: 1.0,
            max_iterations: 50,
            rotation_tol_rad: 1e-6,
            translation_tol_m: 1e-5,
            parallel: true,
            covariance_inflation: 1.0,
            min_correspondences: 20,
        }
    }
}

/// The outcome of a registration.
#[derive(Clone, Debug, PartialEq)]
pub struct RegistrationResult {
    /// The estimate.
    pub target_from_source: Pose,
    /// Gauss-Newton information (x y z rx ry rz, right perturbation), unscaled.
    pub information: Mat6,
    /// Covariance of the estimate (right perturbation).
    pub covariance: Mat6,
    /// Correspondences at the last iteration.
    pub inliers: usize,
    /// Root mean square of the Euclidean residuals of the inliers [m].
    pub rmse_m: f64,
    /// The step tolerance was reached.
    pub converged: bool,
    /// Iterations run.
    pub iterations: usize,
}

/// Why a registration could not run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// The source or target has no points.
    #[error("cannot register an empty {0} cloud")]
    Empty(&'static str),
    /// Too few source points found a target point within the correspondence distance: the
    /// clouds do not overlap at this initial guess, or the distance is too small.
    #[error("only {found} correspondences within {max_m} m (need {needed}): the scans do not overlap from this initial guess")]
    TooFewCorrespondences {
        /// Found.
        found: usize,
        /// Needed.
        needed: usize,
        /// Distance used [m].
        max_m: f64,
    },
}

impl Target for PreparedCloud {
    type Key = usize;

    fn correspond(&self, q: &Vec3) -> Option<Element<'_, usize>> {
        let (j, _) = self.index.nearest(q)?;
        Some(Element {
            key: j,
            mean: &self.points[j],
            cov: &self.covs[j],
            normal: Some(&self.normals[j]),
        })
    }
}

impl RegistrationParams {
    /// How its correspondences become normal equations.
    pub fn linearization(&self) -> Linearization {
        Linearization {
            factor: self.factor,
            kernel: self.kernel,
            kernel_on: KernelOn::Mahalanobis,
            max_correspondence_m: self.max_correspondence_m,
            parallel: self.parallel,
        }
    }
}

/// Normal equations of `source` against `target` at `t`.
pub fn linearize(
    target: &PreparedCloud,
    source: &PreparedCloud,
    t: &Pose,
    params: &RegistrationParams,
) -> Normal {
    crate::target::linearize(
        target,
        &source.points,
        &source.covs,
        t,
        &params.linearization(),
    )
}

/// Registration as a least-squares problem for the workspace's solver.
struct Registration<'a> {
    target: &'a PreparedCloud,
    source: &'a PreparedCloud,
    params: &'a RegistrationParams,
}

impl Problem for Registration<'_> {
    type State = Pose;
    type Error = RegistrationError;

    fn normal_equations(&mut self, t: &Pose) -> Result<Option<NormalEquations>, RegistrationError> {
        let n = linearize(self.target, self.source, t, self.params);
        if n.count < self.params.min_correspondences {
            return Err(RegistrationError::TooFewCorrespondences {
                found: n.count,
                needed: self.params.min_correspondences,
                max_m: self.params.max_correspondence_m,
            });
        }
        Ok(Some((
            DMatrix::from_column_slice(6, 6, n.h.as_slice()),
            DVector::from_column_slice(n.g.as_slice()),
        )))
    }

    fn cost(&mut self, t: &Pose) -> f64 {
        linearize(self.target, self.source, t, self.params).chi2
    }

    fn retract(&self, t: &Pose, step: &DVector<f64>) -> Pose {
        let mut out = t * se3::exp(&Vec6::from_column_slice(step.as_slice()));
        out.rotation.renormalize_fast();
        out
    }

    fn is_small(&self, step: &DVector<f64>) -> bool {
        step.rows(3, 3).norm() < self.params.rotation_tol_rad
            && step.rows(0, 3).norm() < self.params.translation_tol_m
    }
}

/// Gauss-Newton, the correspondences re-found at every iteration: a tiny Levenberg term
/// (relative to the largest diagonal entry) keeps degenerate geometry (a corridor) from
/// exploding.
pub const GAUSS_NEWTON_DAMPING: f64 = 1e-9;

/// Register `source` to `target` from `initial` (`target_from_source`).
pub fn register(
    target: &PreparedCloud,
    source: &PreparedCloud,
    initial: &Pose,
    params: &RegistrationParams,
) -> Result<RegistrationResult, RegistrationError> {
    if target.points.is_empty() {
        return Err(RegistrationError::Empty("target"));
    }
    if source.points.is_empty() {
        return Err(RegistrationError::Empty("source"));
    }
    let solver = SolverParams {
        max_iterations: params.max_iterations,
        damping: Damping::GaussNewton {
            relative: GAUSS_NEWTON_DAMPING,
        },
        linear: LinearSolve::Cholesky,
    };
    let mut problem = Registration {
        target,
        source,
        params,
    };
    let out = solve(&mut problem, *initial, &solver)?;
    let (t, converged, iterations) = (
        out.state,
        out.termination == Termination::Converged,
        out.iterations,
    );
    let last = linearize(target, source, &t, params);
    let dof = (last.count as f64 * dof_per_residual(params.factor) - 6.0).max(1.0);
    let sigma2 = last.chi2 / dof;
    let covariance = covariance_from_information(&last.h) * sigma2 * params.covariance_inflation;
    Ok(RegistrationResult {
        target_from_source: t,
        information: last.h,
        covariance,
        inliers: last.count,
        rmse_m: (last.sq / last.count.max(1) as f64).sqrt(),
        converged,
        iterations,
    })
}

/// Degrees of freedom each residual contributes to the chi-square. A GICP residual weighted by
/// plane-regularised covariances `(eps, 1, 1)` is, in effect, one number: its component along
/// the normal dominates the weight by `1/eps`, and the in-plane components mostly measure point
/// spacing, not noise. Counting it as 1 makes the residual-noise scale, and so the covariance,
/// consistent (tests/covariance_nees.rs).
fn dof_per_residual(f: Factor) -> f64 {
    match f {
        Factor::PointToPlane | Factor::Gicp => 1.0,
        Factor::PointToPoint => 3.0,
    }
}
