//! The one damped least-squares solver of the workspace: Gauss-Newton with a fixed small
//! damping, or Levenberg-Marquardt (an adaptive damping that acts as a trust region, a step
//! kept only when it lowers the cost). Registration, the odometry's scan-to-map match and
//! hand-eye each give their own residual through [`Problem`]; this loop is written once. A
//! problem whose model is re-formed at each linearisation (an ICP: correspondences and robust
//! weights) gives that model's cost ([`Problem::model_cost`]), and Levenberg-Marquardt judges
//! each step against the model it came from.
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
    /// For a problem whose model changes between linearisations (an ICP's correspondences
    /// and robust weights, re-formed at each): the cost of the model the last
    /// [`Problem::normal_equations`] formed, at its own point. Levenberg-Marquardt then judges
    /// each step against the model it was computed from ([`Problem::cost`] evaluating that
    /// model, not re-forming it). `None` (the default): one fixed cost.
    fn model_cost(&self) -> Option<f64> {
        None
    }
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
        /// A step below the tolerance ([`Problem::is_small`]) is still taken when it does not
        /// raise the cost, as Gauss-Newton takes it; the normal equations of its start then
        /// stand for the estimate's ([`Outcome::normal_equations`]), to within that step.
        take_small_step: bool,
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
    /// Steps Levenberg-Marquardt tried and rejected (the cost rose), each followed by a more
    /// damped one; zero for Gauss-Newton, which takes every step.
    pub rejected: usize,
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
            take_small_step,
        } => levenberg_marquardt(
            problem,
            start,
            params,
            Lm {
                initial_lambda,
                max_tries,
                relative_decrease,
                take_small_step,
            },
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
        rejected: 0,
    })
}

/// The settings of [`Damping::LevenbergMarquardt`].
struct Lm {
    initial_lambda: f64,
    max_tries: usize,
    relative_decrease: f64,
    take_small_step: bool,
}

fn levenberg_marquardt<P: Problem>(
    problem: &mut P,
    start: P::State,
    params: &SolverParams,
    lm: Lm,
) -> Result<Outcome<P::State>, P::Error> {
    let Lm {
        initial_lambda,
        max_tries,
        relative_decrease,
        take_small_step,
    } = lm;
    let mut x = start;
    // Evaluated at the first linearisation: a problem with a model cost has no model before.
    let mut current = f64::NAN;
    let mut lambda = initial_lambda;
    let mut iterations = 0;
    let mut last_step = DVector::zeros(0);
    let mut at_x = None;
    let mut rejected = 0;
    let mut termination = Termination::IterationLimit;
    'outer: while iterations < params.max_iterations {
        iterations += 1;
        let Some((h, g)) = problem.normal_equations(&x)? else {
            termination = Termination::Stopped;
            break;
        };
        if let Some(c) = problem.model_cost() {
            current = c;
        } else if current.is_nan() {
            current = problem.cost(&x);
        }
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
                if take_small_step {
                    let candidate = problem.retract(&x, &step);
                    let c = problem.cost(&candidate);
                    if c <= current {
                        x = candidate;
                        current = c;
                        last_step = step;
                    }
                }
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
            rejected += 1;
            lambda *= 10.0;
        }
        if !improved {
            at_x = Some((h, g));
            termination = Termination::NoDecrease;
            break;
        }
    }
    if current.is_nan() {
        current = problem.cost(&x);
    }
    Ok(Outcome {
        state: x,
        iterations,
        termination,
        last_step,
        normal_equations: at_x,
        cost: current,
        rejected,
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
                take_small_step: false,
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

    /// A location fit with robust weights re-formed at every linearisation (IRLS): each step
    /// is judged by the weighted model it came from ([`Problem::model_cost`]), so
    /// Levenberg-Marquardt reaches the reweighting's fixed point, not the first model's
    /// minimum, and never takes a step its own model calls worse.
    #[test]
    fn levenberg_marquardt_judges_each_step_by_its_own_model() {
        struct Location {
            data: Vec<f64>,
            weights: Vec<f64>,
            model: f64,
            worse_steps: usize,
        }
        impl Location {
            fn frozen(&self, x: f64) -> f64 {
                self.data
                    .iter()
                    .zip(&self.weights)
                    .map(|(d, w)| w * (x - d).powi(2))
                    .sum()
            }
        }
        impl Problem for Location {
            type State = f64;
            type Error = ();
            fn normal_equations(&mut self, x: &f64) -> Result<Option<NormalEquations>, ()> {
                // The step that led here, judged by the model it came from.
                if !self.weights.is_empty() && self.frozen(*x) > self.model {
                    self.worse_steps += 1;
                }
                // Geman-McClure weights on the squared residual, scale 1.
                self.weights = self
                    .data
                    .iter()
                    .map(|d| 1.0 / (1.0 + (x - d).powi(2)).powi(2))
                    .collect();
                self.model = self.frozen(*x);
                let h: f64 = self.weights.iter().sum();
                let g: f64 = self
                    .data
                    .iter()
                    .zip(&self.weights)
                    .map(|(d, w)| w * (x - d))
                    .sum();
                Ok(Some((
                    DMatrix::from_element(1, 1, h),
                    DVector::from_element(1, g),
                )))
            }
            fn cost(&mut self, x: &f64) -> f64 {
                self.frozen(*x)
            }
            fn model_cost(&self) -> Option<f64> {
                Some(self.model)
            }
            fn retract(&self, x: &f64, s: &DVector<f64>) -> f64 {
                x + s[0]
            }
            fn is_small(&self, s: &DVector<f64>) -> bool {
                s.norm() < 1e-12
            }
        }
        let mut p = Location {
            data: vec![-0.1, 0.0, 0.1, 0.2, 6.0],
            weights: Vec::new(),
            model: 0.0,
            worse_steps: 0,
        };
        let out = solve(&mut p, 3.0, &lm(100)).unwrap();
        assert!(out.termination.at_minimum(), "{:?}", out.termination);
        // The fixed point: the weighted mean under its own weights.
        let w: Vec<f64> = p
            .data
            .iter()
            .map(|d| 1.0 / (1.0 + (out.state - d).powi(2)).powi(2))
            .collect();
        let mean = p.data.iter().zip(&w).map(|(d, w)| d * w).sum::<f64>() / w.iter().sum::<f64>();
        assert!(
            (out.state - mean).abs() < 1e-9,
            "{} against {mean}",
            out.state
        );
        assert!(
            out.state.abs() < 0.1,
            "the outlier at 6 is down-weighted: {}",
            out.state
        );
        assert_eq!(
            p.worse_steps, 0,
            "a step its own model calls worse was taken"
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
