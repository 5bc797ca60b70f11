//! The one damped least-squares solver of the workspace: Gauss-Newton with a fixed small
//! damping, or Levenberg-Marquardt (an adaptive damping that acts as a trust region, a step
//! kept only when it lowers the cost). Registration, the odometry's scan-to-map match and
//! hand-eye each give their own residual through [`Problem`]; this loop is written once.
//!
//! A run ends [`Termination::Converged`] (the step, or the cost's decrease, fell below the
//! problem's tolerance), [`Termination::NoDecrease`] (Levenberg-Marquardt: no damped step,
//! down to a steepest-descent step a million times shorter, lowered the cost: the gradient
//! is zero to numerical precision), [`Termination::IterationLimit`] (stopped with the best
//! estimate so far), or [`Termination::Stopped`] (the problem could not be linearised, or
//! the normal equations could not be solved, at the current estimate).

use nalgebra::{DMatrix, DVector};

/// Normal equations `(H, g)` in the coordinates of the step.
pub type NormalEquations = (DMatrix<f64>, DVector<f64>);

/// A least-squares problem on a manifold: its normal equations, its cost, and how a step
/// moves an estimate.
pub trait Problem {
    /// The estimate (a pose, say).
    type State: Clone;
    /// Why the problem cannot be linearised at all (returned to the caller as is).
    type Error;
    /// Normal equations `(H, g)` at `x` (`H = J^T W J`, `g = J^T W r` with the robust
    /// kernel's weights), in the coordinates of the step. `Ok(None)` stops the solver with the
    /// current estimate (too few correspondences here, say).
    fn normal_equations(&mut self, x: &Self::State)
        -> Result<Option<NormalEquations>, Self::Error>;
    /// The (robust) cost at `x`; only Levenberg-Marquardt calls it.
    fn cost(&mut self, x: &Self::State) -> f64;
    /// `x` moved by `step` (a right perturbation, say).
    fn retract(&self, x: &Self::State, step: &DVector<f64>) -> Self::State;
    /// True when `step` is too small to matter: the solver has converged.
    fn is_small(&self, step: &DVector<f64>) -> bool;
}

/// How each step is damped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Damping {
    /// Gauss-Newton: `H + relative * max(diag H) I`, every step taken (the small Levenberg
    /// term keeps degenerate geometry, a corridor, from exploding). For problems whose cost
    /// changes with the linearisation (correspondences re-found at every iteration).
    GaussNewton {
        /// Damping relative to the largest diagonal entry.
        relative: f64,
    },
    /// Levenberg-Marquardt: `H + lambda diag(H)`, `lambda` divided by 10 after a step that
    /// lowers the cost and multiplied by 10 after one that does not (then retried).
    LevenbergMarquardt {
        /// Initial `lambda`.
        initial_lambda: f64,
        /// Damped steps tried per iteration before giving up.
        max_tries: usize,
        /// Converged when a step lowers the cost by less than this fraction of it.
        relative_decrease: f64,
    },
}

/// How the damped normal equations are solved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinearSolve {
    /// Cholesky; a system that is not positive definite stops the solver.
    Cholesky,
    /// Symmetric eigen-decomposition, ignoring eigen-directions below this fraction of the
    /// largest eigenvalue (a truncated pseudo-inverse: undetermined directions stay put).
    Truncated(f64),
}

/// Settings of [`solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverParams {
    /// Iteration limit (linearisations).
    pub max_iterations: usize,
    /// The damping.
    pub damping: Damping,
    /// The linear solve.
    pub linear: LinearSolve,
}

/// Why [`solve`] stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// The step (or the decrease of the cost) fell below the tolerance.
    Converged,
    /// No damped step lowered the cost: at a minimum to numerical precision.
    NoDecrease,
    /// The iteration limit stopped it; the estimate is the best found.
    IterationLimit,
    /// The problem could not be linearised, or its normal equations solved, at the estimate.
    Stopped,
}

impl Termination {
    /// The estimate is a minimum (to the tolerance, or to numerical precision).
    pub fn at_minimum(self) -> bool {
        matches!(self, Self::Converged | Self::NoDecrease)
    }
}

/// What [`solve`] found.
#[derive(Clone, Debug)]
pub struct Outcome<S> {
    /// The estimate.
    pub state: S,
    /// Iterations (linearisations) run.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// The last step taken (zero when none was): how far the estimate still moved when the
    /// iteration limit stopped it.
    pub last_step: DVector<f64>,
    /// The normal equations at the final estimate, when the last linearisation was there
    /// (Levenberg-Marquardt; `None` when the estimate moved after it).
    pub normal_equations: Option<NormalEquations>,
    /// Cost at the estimate (Levenberg-Marquardt; `NaN` for Gauss-Newton, which does not
    /// evaluate it).
    pub cost: f64,
}

/// The smallest `lambda` of Levenberg-Marquardt (below it the damping is rounding).
const MIN_LAMBDA: f64 = 1e-12;

fn linear_solve(a: DMatrix<f64>, b: &DVector<f64>, how: LinearSolve) -> Option<DVector<f64>> {
    match how {
        LinearSolve::Cholesky => a.cholesky().map(|c| c.solve(b)),
        LinearSolve::Truncated(rel) => {
            let eig = a.symmetric_eigen();
            let max = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(*v));
            let mut x = DVector::zeros(b.len());
            for k in 0..eig.eigenvalues.len() {
                let l = eig.eigenvalues[k];
                if l > rel * max && l > 0.0 {
                    let v = eig.eigenvectors.column(k);
                    x += v * (v.dot(b) / l);
                }
            }
            Some(x)
        }
    }
}

/// Minimise `problem` from `start`.
pub fn solve<P: Problem>(
    problem: &mut P,
    start: P::State,
    params: &SolverParams,
) -> Result<Outcome<P::State>, P::Error> {
    match params.damping {
        Damping::GaussNewton { relative } => gauss_newton(problem, start, params, relative),
        Damping::LevenbergMarquardt {
            initial_lambda,
            max_tries,
            relative_decrease,
        } => levenberg_marquardt(
            problem,
            start,
            params,
            initial_lambda,
            max_tries,
            relative_decrease,
        ),
    }
}

fn gauss_newton<P: Problem>(
    problem: &mut P,
    start: P::State,
    params: &SolverParams,
    relative: f64,
) -> Result<Outcome<P::State>, P::Error> {
    let mut x = start;
    let mut iterations = 0;
    let mut last_step = DVector::zeros(0);
    let mut termination = Termination::IterationLimit;
    while iterations < params.max_iterations {
        iterations += 1;
        let Some((mut h, g)) = problem.normal_equations(&x)? else {
            termination = Termination::Stopped;
            break;
        };
        let scale = h.diagonal().max().max(1e-12);
        for d in 0..h.nrows() {
            h[(d, d)] += relative * scale;
        }
        let Some(step) = linear_solve(h, &g, params.linear).map(|s| -s) else {
            termination = Termination::Stopped;
            break;
        };
        x = problem.retract(&x, &step);
        let small = problem.is_small(&step);
        last_step = step;
        if small {
            termination = Termination::Converged;
            break;
        }
    }
    Ok(Outcome {
        state: x,
        iterations,
        termination,
        last_step,
        normal_equations: None,
        cost: f64::NAN,
    })
}

fn levenberg_marquardt<P: Problem>(
    problem: &mut P,
    start: P::State,
    params: &SolverParams,
    initial_lambda: f64,
    max_tries: usize,
    relative_decrease: f64,
) -> Result<Outcome<P::State>, P::Error> {
    let mut x = start;
    let mut current = problem.cost(&x);
    let mut lambda = initial_lambda;
    let mut iterations = 0;
    let mut last_step = DVector::zeros(0);
    let mut at_x = None;
    let mut termination = Termination::IterationLimit;
    'outer: while iterations < params.max_iterations {
        iterations += 1;
        let Some((h, g)) = problem.normal_equations(&x)? else {
            termination = Termination::Stopped;
            break;
        };
        let rhs = -&g;
        let mut improved = false;
        for _ in 0..max_tries {
            let mut damped = h.clone();
            for d in 0..damped.nrows() {
                damped[(d, d)] += lambda * h[(d, d)];
            }
            let Some(step) = linear_solve(damped, &rhs, params.linear) else {
                lambda *= 10.0;
                continue;
            };
            if problem.is_small(&step) {
                at_x = Some((h, g));
                termination = Termination::Converged;
                break 'outer;
            }
            let candidate = problem.retract(&x, &step);
            let c = problem.cost(&candidate);
            if c <= current {
                x = candidate;
                let decrease = current - c;
                current = c;
                lambda = (lambda * 0.1).max(MIN_LAMBDA);
                last_step = step;
                improved = true;
                if decrease <= relative_decrease * current.max(1e-300) {
                    termination = Termination::Converged;
                    break 'outer;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            at_x = Some((h, g));
            termination = Termination::NoDecrease;
            break;
        }
    }
    Ok(Outcome {
        state: x,
        iterations,
        termination,
        last_step,
        normal_equations: at_x,
        cost: current,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: r = (10 (y - x^2), 1 - x), minimum at (1, 1).
    struct Rosenbrock;

    impl Problem for Rosenbrock {
        type State = [f64; 2];
        type Error = ();
        fn normal_equations(&mut self, p: &[f64; 2]) -> Result<Option<NormalEquations>, ()> {
            let [x, y] = *p;
            let r = DVector::from_vec(vec![10.0 * (y - x * x), 1.0 - x]);
            let j = DMatrix::from_row_slice(2, 2, &[-20.0 * x, 10.0, -1.0, 0.0]);
            Ok(Some((j.transpose() * &j, j.transpose() * r)))
        }
        fn cost(&mut self, p: &[f64; 2]) -> f64 {
            let [x, y] = *p;
            (10.0 * (y - x * x)).powi(2) + (1.0 - x).powi(2)
        }
        fn retract(&self, p: &[f64; 2], s: &DVector<f64>) -> [f64; 2] {
            [p[0] + s[0], p[1] + s[1]]
        }
        fn is_small(&self, s: &DVector<f64>) -> bool {
            s.norm() < 1e-12
        }
    }

    fn lm(max_iterations: usize) -> SolverParams {
        SolverParams {
            max_iterations,
            damping: Damping::LevenbergMarquardt {
                initial_lambda: 1e-3,
                max_tries: 12,
                relative_decrease: 1e-15,
            },
            linear: LinearSolve::Cholesky,
        }
    }

    #[test]
    fn levenberg_marquardt_finds_the_minimum_and_says_so() {
        let out = solve(&mut Rosenbrock, [-1.2, 1.0], &lm(200)).unwrap();
        assert!(out.termination.at_minimum(), "{:?}", out.termination);
        assert!((out.state[0] - 1.0).abs() < 1e-6 && (out.state[1] - 1.0).abs() < 1e-6);
        assert!(out.cost < 1e-12);
    }

    #[test]
    fn the_iteration_limit_is_reported_with_the_best_estimate() {
        let start = [-1.2, 1.0];
        let out = solve(&mut Rosenbrock, start, &lm(3)).unwrap();
        assert_eq!(out.termination, Termination::IterationLimit);
        assert_eq!(out.iterations, 3);
        assert!(
            out.cost < Rosenbrock.cost(&start),
            "the best estimate, not the start"
        );
    }

    #[test]
    fn gauss_newton_converges_on_a_linear_problem_in_one_step() {
        struct Line;
        impl Problem for Line {
            type State = f64;
            type Error = ();
            fn normal_equations(&mut self, x: &f64) -> Result<Option<NormalEquations>, ()> {
                Ok(Some((
                    DMatrix::from_element(1, 1, 4.0),
                    DVector::from_element(1, 4.0 * (x - 3.0)),
                )))
            }
            fn cost(&mut self, x: &f64) -> f64 {
                (x - 3.0).powi(2)
            }
            fn retract(&self, x: &f64, s: &DVector<f64>) -> f64 {
                x + s[0]
            }
            fn is_small(&self, s: &DVector<f64>) -> bool {
                s.norm() < 1e-9
            }
        }
        let params = SolverParams {
            max_iterations: 10,
            damping: Damping::GaussNewton { relative: 0.0 },
            linear: LinearSolve::Cholesky,
        };
        let out = solve(&mut Line, 0.0, &params).unwrap();
        assert_eq!(out.termination, Termination::Converged);
        assert!((out.state - 3.0).abs() < 1e-12);
        assert_eq!(
            out.iterations, 2,
            "one step, then a zero step that confirms it"
        );
    }
}
