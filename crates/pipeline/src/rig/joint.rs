//! One estimate for a rig of three or more sensors: each sensor's pose `ref_from_k` and clock
//! offset `d_k` relative to the reference (sensor 0), fitted to the pairwise estimates between
//! every two sensors, so that the result is cycle-consistent by construction.
//!
//! A pairwise estimate `(i, j)` measures `i_from_j = X_i^-1 X_j` and the offset `d_j - d_i`
//! (b's stamp `t` was taken at `t - d` on a's clock: a stamp `t` of `j` is `t - d_j` on the
//! reference's clock and `t - d_j + d_i` on `i`'s). The residual is
//! `[Log(Z_ij^-1 X_i^-1 X_j); d_j - d_i - d_ij]`, weighted by the inverse of the pairwise
//! 7x7 covariance (its right perturbation is the residual's, to first order), minimised by
//! the workspace's solver; the joint covariance is the inverse Gauss-Newton information.
//!
//! The pairwise estimates share data: each sensor's trajectory enters the `n - 1` pairs with
//! the others, so weighting them as independent would count its noise `n - 1` times (on the
//! demo's three lidars the joint covariance came out smaller than the pairwise one while the
//! joint error did not: 7-D NEES 39 and 16 against 20 and 11 pairwise). Each pairwise
//! covariance is therefore multiplied by `n - 1` before the fusion, which divides every
//! trajectory's information equally among its uses (covariance intersection with equal
//! weights): conservative, never overconfident whatever the correlation.
//!
//! What a sensor's pair with the reference does not determine (`held`: planar motion's
//! height, an undetermined clock offset) stays where that pair held it (its prior, or zero):
//! the joint fit moves only the other directions. Left free, a held direction's tiny
//! information let the fit slide it by metres to absorb millimetres of the other pairs'
//! residuals (a wheeled rig in the hall: height 0 held pairwise came out -2.4 m jointly).

use lidarcal_core::solver::{
    solve, Damping, LinearSolve, NormalEquations, Problem, SolverParams, Termination,
};
use lidarcal_core::{se3, Pose, Vec6};
use nalgebra::{DMatrix, DVector, SVector};

/// A 7x7 matrix (extrinsic x y z rx ry rz, then the clock offset).
pub use lidarcal_core::Mat7;
use lidarcal_core::Vec7;

/// One pairwise estimate between sensors `i` and `j` (indices into the rig, 0 the reference).
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// Parent sensor.
    pub i: usize,
    /// Child sensor.
    pub j: usize,
    /// The estimate `i_from_j`.
    pub i_from_j: Pose,
    /// The estimated offset of j against i [s].
    pub offset_s: f64,
    /// Its 7x7 covariance (right perturbation of `i_from_j`, then the offset).
    pub covariance: Mat7,
    /// Orthonormal directions (in the same 7 coordinates) the pair did not determine and
    /// held; for a pair with the reference they are held in the joint estimate too.
    pub held: Vec<SVector<f64, 7>>,
}

/// The joint estimate.
#[derive(Clone, Debug)]
pub struct JointEstimate {
    /// `ref_from_k` for every sensor (identity for the reference).
    pub ref_from: Vec<Pose>,
    /// `d_k` for every sensor (0 for the reference) [s].
    pub offsets_s: Vec<f64>,
    /// Joint covariance of (sensor 1's 7, sensor 2's 7, ...), each block's right perturbation
    /// of `ref_from_k` then `d_k`.
    pub covariance: DMatrix<f64>,
    /// Final weighted cost (chi-square with `7 (m - n + 1)` degrees of freedom for `m`
    /// measurements of `n` sensors when the pairwise covariances are right).
    pub cost: f64,
    /// Why the solver stopped.
    pub termination: Termination,
}

impl JointEstimate {
    /// The 7x7 covariance block of sensor `k` (k >= 1).
    pub fn block(&self, k: usize) -> Mat7 {
        let o = 7 * (k - 1);
        Mat7::from_fn(|r, c| self.covariance[(o + r, o + c)])
    }
}

/// Why no joint estimate.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum JointError {
    /// A measurement's covariance is not positive definite.
    #[error("the pairwise estimate of sensors {i} and {j} has no usable covariance")]
    Covariance {
        /// Parent.
        i: usize,
        /// Child.
        j: usize,
    },
    /// The measurements do not connect every sensor to the reference.
    #[error("the pairwise estimates do not connect every sensor to the reference")]
    Disconnected,
}

struct Fusion<'a> {
    n: usize,
    measurements: &'a [Measurement],
    information: Vec<Mat7>,
    /// Per sensor k >= 1, the projector onto the directions the fit may move.
    free: Vec<Mat7>,
}

type State = Vec<(Pose, f64)>;

impl Fusion<'_> {
    fn residual(&self, x: &State, m: &Measurement) -> Vec7 {
        let e = se3::log(&(m.i_from_j.inverse() * x[m.i].0.inverse() * x[m.j].0));
        let mut r = Vec7::zeros();
        r.fixed_rows_mut::<6>(0).copy_from(&e);
        r[6] = x[m.j].1 - x[m.i].1 - m.offset_s;
        r
    }

    fn moved(&self, x: &State, step: &DVector<f64>) -> State {
        let mut y = x.clone();
        for k in 1..self.n {
            let o = 7 * (k - 1);
            let d = self.free[k - 1] * Vec7::from_fn(|r, _| step[o + r]);
            let d6 = Vec6::from_fn(|r, _| d[r]);
            y[k] = (x[k].0 * se3::exp(&d6), x[k].1 + d[6]);
        }
        y
    }

    /// The block-diagonal projector onto the free directions.
    fn projector(&self) -> DMatrix<f64> {
        let dim = 7 * (self.n - 1);
        let mut p = DMatrix::zeros(dim, dim);
        for (k, f) in self.free.iter().enumerate() {
            p.view_mut((7 * k, 7 * k), (7, 7)).copy_from(f);
        }
        p
    }
}

/// Central-difference step of the numerical Jacobian (the problem is small: 7 (n - 1)
/// unknowns, one residual of 7 per pair).
const DIFF_STEP: f64 = 1e-7;

impl Problem for Fusion<'_> {
    type State = State;
    type Error = std::convert::Infallible;

    fn normal_equations(&mut self, x: &State) -> Result<Option<NormalEquations>, Self::Error> {
        let dim = 7 * (self.n - 1);
        let mut h = DMatrix::zeros(dim, dim);
        let mut g = DVector::zeros(dim);
        for (m, w) in self.measurements.iter().zip(&self.information) {
            let r = self.residual(x, m);
            let mut j = DMatrix::zeros(7, dim);
            for c in 0..dim {
                let mut e = DVector::zeros(dim);
                e[c] = DIFF_STEP;
                let plus = self.residual(&self.moved(x, &e), m);
                let minus = self.residual(&self.moved(x, &(-e)), m);
                j.set_column(c, &((plus - minus) / (2.0 * DIFF_STEP)));
            }
            let w = DMatrix::from_column_slice(7, 7, w.as_slice());
            let jtw = j.transpose() * w;
            h += &jtw * &j;
            g += jtw * DVector::from_column_slice(r.as_slice());
        }
        // The Jacobian's columns along held directions are zero (moved() projects), so the
        // information there is zero: an identity keeps the system solvable, the step there 0.
        let p = self.projector();
        let held = DMatrix::identity(dim, dim) - &p;
        Ok(Some((&p * h * &p + held, &p * g)))
    }

    fn cost(&mut self, x: &State) -> f64 {
        self.measurements
            .iter()
            .zip(&self.information)
            .map(|(m, w)| {
                let r = self.residual(x, m);
                (w * r).dot(&r)
            })
            .sum()
    }

    fn retract(&self, x: &State, step: &DVector<f64>) -> State {
        self.moved(x, step)
    }

    fn is_small(&self, step: &DVector<f64>) -> bool {
        step.norm() < 1e-10
    }
}

/// The joint estimate of `n` sensors from `measurements`, started from the estimates of
/// every sensor against the reference (measurements with `i == 0`).
pub fn joint_estimate(n: usize, measurements: &[Measurement]) -> Result<JointEstimate, JointError> {
    // Each trajectory's information divided among the n - 1 pairs it enters (module docs).
    let shared = (n.max(2) - 1) as f64;
    let information = measurements
        .iter()
        .map(|m| {
            (m.covariance * shared)
                .cholesky()
                .map(|c| c.inverse())
                .ok_or(JointError::Covariance { i: m.i, j: m.j })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut start: State = vec![(Pose::identity(), 0.0); n];
    for (k, s) in start.iter_mut().enumerate().skip(1) {
        let m = measurements
            .iter()
            .find(|m| m.i == 0 && m.j == k)
            .ok_or(JointError::Disconnected)?;
        *s = (m.i_from_j, m.offset_s);
    }
    let mut free = Vec::with_capacity(n - 1);
    let mut held_covariance = DMatrix::zeros(7 * (n - 1), 7 * (n - 1));
    for k in 1..n {
        let m = measurements
            .iter()
            .find(|m| m.i == 0 && m.j == k)
            .ok_or(JointError::Disconnected)?;
        let mut f = Mat7::identity();
        for h in &m.held {
            f -= h * h.transpose();
        }
        let h = Mat7::identity() - f;
        // Along the held directions the reference pair's covariance (its prior's, or the
        // unknown variance) is the joint one.
        held_covariance
            .view_mut((7 * (k - 1), 7 * (k - 1)), (7, 7))
            .copy_from(&(h * m.covariance * h));
        free.push(f);
    }
    let mut problem = Fusion {
        n,
        measurements,
        information,
        free,
    };
    let params = SolverParams {
        max_iterations: 50,
        damping: Damping::LevenbergMarquardt {
            initial_lambda: 1e-6,
            max_tries: 12,
            relative_decrease: 1e-14,
            take_small_step: false,
        },
        linear: LinearSolve::Cholesky,
    };
    let Ok(out) = solve(&mut problem, start, &params);
    let Ok(normal) = problem.normal_equations(&out.state);
    let p = problem.projector();
    let covariance = normal
        .and_then(|(h, _)| h.cholesky())
        .map(|c| &p * c.inverse() * &p + held_covariance)
        .ok_or(JointError::Disconnected)?;
    let cost = problem.cost(&out.state);
    Ok(JointEstimate {
        ref_from: out.state.iter().map(|s| s.0).collect(),
        offsets_s: out.state.iter().map(|s| s.1).collect(),
        covariance,
        cost,
        termination: out.termination,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(v: [f64; 6]) -> Pose {
        se3::exp(&Vec6::from_row_slice(&v))
    }

    /// Three consistent measurements give back their poses; a disagreeing one is split by
    /// weight, and the result is cycle-consistent.
    #[test]
    fn fuses_three_sensors_into_one_consistent_rig() {
        let x1 = pose([0.5, -0.2, 0.1, 0.02, 0.3, -0.1]);
        let x2 = pose([-0.4, 0.3, 0.2, -0.5, 0.1, 0.8]);
        let (d1, d2) = (0.037, -0.12);
        let cov = Mat7::from_diagonal(&SVector::<f64, 7>::from_row_slice(&[
            1e-6, 1e-6, 1e-6, 1e-8, 1e-8, 1e-8, 1e-8,
        ]));
        let m = |i: usize, j: usize, p: Pose, d: f64| Measurement {
            held: Vec::new(),
            i,
            j,
            i_from_j: p,
            offset_s: d,
            covariance: cov,
        };
        let bias = pose([0.003, 0.0, 0.0, 0.0, 0.0, 0.001]);
        let ms = vec![
            m(0, 1, x1, d1),
            m(0, 2, x2, d2),
            m(1, 2, x1.inverse() * x2 * bias, d2 - d1 + 3e-4),
        ];
        let e = joint_estimate(3, &ms).unwrap();
        assert!(e.termination.at_minimum(), "{:?}", e.termination);
        // Equal weights: the offset's disagreement of 0.3 ms is split in three.
        assert!(
            (e.offsets_s[2] - e.offsets_s[1] - (d2 - d1 + 2e-4)).abs() < 1e-9,
            "{:?}",
            e.offsets_s
        );
        // The poses move by a fraction of the pose disagreement.
        let moved = se3::log(&(x1.inverse() * e.ref_from[1])).norm();
        assert!(moved > 0.0 && moved < se3::log(&bias).norm(), "{moved}");
        // Three measurements of two sensors: one degree of freedom in seven dimensions.
        assert!(e.cost > 0.0);
        assert_eq!(e.covariance.nrows(), 14);
        // Two of the three measurements inform sensor 1 directly or through sensor 2, each
        // trajectory's information shared between its two pairs.
        assert!(
            e.block(1)[(0, 0)] > 1e-6 && e.block(1)[(0, 0)] < 2e-6,
            "{}",
            e.block(1)[(0, 0)]
        );
    }

    /// A direction the reference pairs held (height, with the unknown variance there) stays
    /// where they held it, however the other pairs disagree elsewhere; its covariance is the
    /// pair's.
    #[test]
    fn held_directions_stay_where_the_reference_pairs_held_them() {
        let x1 = pose([0.5, -0.2, 0.0, 0.001, 0.002, 1.5]);
        let x2 = pose([-0.4, 0.3, -0.45, -0.002, 0.15, 0.0]);
        let big = lidarcal_core::UNKNOWN_VARIANCE;
        let cov = Mat7::from_diagonal(&SVector::<f64, 7>::from_row_slice(&[
            1e-4, 1e-4, big, 1e-6, 1e-6, 1e-6, 1e-8,
        ]));
        // The parent's vertical in the child's axes (right perturbations), as the hand-eye
        // states it for planar motion.
        let up = |p: &Pose| {
            let v = p.rotation.inverse() * lidarcal_core::Vec3::z();
            SVector::<f64, 7>::from_fn(|r, _| if r < 3 { v[r] } else { 0.0 })
        };
        let m = |i: usize, j: usize, p: Pose, held: Vec<SVector<f64, 7>>| Measurement {
            held,
            i,
            j,
            i_from_j: p,
            offset_s: 0.0,
            covariance: cov,
        };
        // The pair 1-2 disagrees by millimetres in x and y and a few millidegrees.
        let bias = pose([0.004, -0.003, 0.0, 0.0002, -0.0003, 0.0001]);
        let with_held = |p: Pose| {
            let h = up(&p);
            let mut m = m(0, 0, p, vec![h]);
            m.covariance += h * h.transpose() * big;
            m
        };
        let (mut m1, mut m2) = (with_held(x1), with_held(x2));
        (m1.j, m2.j) = (1, 2);
        let x12 = x1.inverse() * x2 * bias;
        let mut m12 = with_held(x12);
        (m12.i, m12.j) = (1, 2);
        let (c1, c2) = (m1.covariance, m2.covariance);
        let ms_cov = |k: usize| if k == 1 { c1 } else { c2 };
        let e = joint_estimate(3, &[m1, m2, m12]).unwrap();
        for (k, x) in [(1, x1), (2, x2)] {
            let (got, want) = (e.ref_from[k].translation.vector.z, x.translation.vector.z);
            assert!(
                (got - want).abs() < 1e-5,
                "sensor {k}: z {got}, held at {want}"
            );
            let h = up(&e.ref_from[k]);
            let var = (h.transpose() * e.block(k) * h)[(0, 0)];
            let start = (up(&x).transpose() * ms_cov(k) * up(&x))[(0, 0)];
            assert!(
                var > big && (var / start - 1.0).abs() < 1e-3,
                "the held variance: {var} (pair: {start})"
            );
        }
    }

    #[test]
    fn a_sensor_not_measured_against_the_reference_is_an_error() {
        let ms = vec![Measurement {
            held: Vec::new(),
            i: 1,
            j: 2,
            i_from_j: Pose::identity(),
            offset_s: 0.0,
            covariance: Mat7::identity(),
        }];
        assert_eq!(
            joint_estimate(3, &ms).unwrap_err(),
            JointError::Disconnected
        );
    }
}
