//! Maximum-likelihood variance components of given covariances: a variance factor on the
//! given motion covariances, one on their drift covariances, and an isotropic part they do
//! not model (see [`crate::noise`]).

use crate::noise::{information_of, unit_covariances, NoiseModel};
use crate::residual::{residual, PairData, XData};
use lidarcal_core::{Mat6, Vec6};

/// Number of variance components: the factor of the given covariances, the factor of the
/// drift covariances, isotropic rotation and translation variances.
const N: usize = 4;

/// A pair's residual and its covariance per unit of each variance component.
type Part = (Vec6, [Mat6; N]);

/// A scoring step is halved at most this many times to keep the likelihood from falling.
const STEP_HALVINGS: usize = 20;

/// Gaussian log-likelihood of the residuals under the components `theta` (up to a constant):
/// `-1/2 sum (log det C_i + r_i^T C_i^-1 r_i)`; minus infinity where a covariance is singular.
fn log_likelihood(parts: &[Part], theta: &[f64; N]) -> f64 {
    parts
        .iter()
        .map(|(r, v)| {
            let cov: Mat6 = (0..N).map(|k| v[k] * theta[k]).sum();
            match cov.cholesky() {
                Some(c) => {
                    let log_det: f64 = 2.0 * c.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
                    -0.5 * (log_det + r.dot(&c.solve(r)))
                }
                None => f64::NEG_INFINITY,
            }
        })
        .sum()
}

/// Iterations of Fisher scoring for the variance components.
const SCORING_ITERATIONS: usize = 30;
/// The variance components are estimated on at most this many pairs (evenly spread): four
/// numbers need far fewer, and the solve stays linear in the pair count.
const MAX_COMPONENT_PAIRS: usize = 1000;

/// Maximum-likelihood variance components of given covariances at `x` on the pairs `used`:
/// the residual covariance of pair `i` is `f G_i + g D_i + u_r^2 M_r,i + u_t^2 M_t,i`, where
/// `G_i` propagates the given covariances, `D_i` the drift covariances (when given, see
/// [`lidarcal_core::MotionPair::a_drift_covariance`]) and `M_r,i`, `M_t,i` unit isotropic
/// rotation and translation noise on both sensors' motions. Fisher scoring (the REML-free
/// form of Helmert's variance component estimation) from `start`, components kept
/// non-negative; `f` is kept positive. Residuals should be free of outliers (gate first).
pub fn estimate_given_components(
    pairs: &[&PairData],
    used: &[usize],
    x: &XData,
    start: f64,
) -> NoiseModel {
    let stride = used.len().div_ceil(MAX_COMPONENT_PAIRS).max(1);
    let unit = NoiseModel::given(1.0);
    let drift = NoiseModel::Given {
        variance_factor: 0.0,
        drift_factor: 1.0,
        extra_rot_std_rad: 0.0,
        extra_trans_std_m: 0.0,
    };
    let parts: Vec<Part> = used
        .iter()
        .step_by(stride)
        .map(|&i| {
            let r = residual(pairs[i], x);
            let (m_r, m_t) = unit_covariances(pairs[i], x, &r);
            let g = unit.residual_covariance(pairs[i], x, &r);
            let d = drift.residual_covariance(pairs[i], x, &r);
            (r, [g, d, m_r, m_t])
        })
        .collect();
    if parts.len() < 10 {
        return NoiseModel::given(start.max(1e-12));
    }
    // The given files' own parts first (the variance factor, and the drift factor when drift
    // covariances were given); then the isotropic part they do not model, kept only when it
    // explains the residuals significantly better. Where the given covariances are themselves
    // isotropic (a fixed noise level per motion, as many odometries write), the isotropic part
    // has the factor's shape: the likelihood is flat along their trade, and a free fit
    // wandered along it (seen: a variance factor of 0.003 with 0.1 deg and 5 mm of
    // "unmodelled" noise in place of a factor of 1, and from there a factor of 0 with 4 deg,
    // which left no rotation above the noise).
    let mean = |f: &dyn Fn(&Part) -> f64| parts.iter().map(f).sum::<f64>() / parts.len() as f64;
    let residual_scale = mean(&|p| p.0.norm_squared()).max(1e-300);
    let trace_scale: [f64; N] = std::array::from_fn(|k| mean(&|p| p.1[k].trace()));
    let has_drift = trace_scale[1] > 0.0;
    let mut own = [0.0; N];
    own[0] = start.max(1e-12);
    if has_drift {
        own[1] = 0.01 * residual_scale / trace_scale[1].max(1e-300);
    }
    let scales = (trace_scale, residual_scale);
    let files = fisher_scoring(&parts, own, [true, has_drift, false, false], scales);
    // The isotropic part starts at 1% of the residuals (a positive start keeps the first
    // Fisher matrix well conditioned).
    let mut with_extra = files;
    for k in 2..N {
        with_extra[k] = 0.01 * residual_scale / trace_scale[k].max(1e-300);
    }
    let extra = fisher_scoring(&parts, with_extra, [true, has_drift, true, true], scales);
    let gain = log_likelihood(&parts, &extra) - log_likelihood(&parts, &files);
    let theta = if gain > EXTRA_MIN_GAIN { extra } else { files };
    NoiseModel::Given {
        variance_factor: theta[0],
        drift_factor: theta[1].max(0.0),
        extra_rot_std_rad: theta[2].max(0.0).sqrt(),
        extra_trans_std_m: theta[3].max(0.0).sqrt(),
    }
}

/// The isotropic part is kept when it raises the log-likelihood by more than this: half the
/// 99% quantile of chi-square with its two degrees of freedom (a likelihood-ratio test).
const EXTRA_MIN_GAIN: f64 = 0.5 * 9.21;

/// Fisher scoring of the components from `theta`, those not `allowed` held at zero; the
/// others kept non-negative (the factor positive) by an active set, each step halved until
/// the likelihood does not fall. `scales` are the components' mean traces and the residuals'
/// mean square, for the convergence test.
fn fisher_scoring(
    parts: &[Part],
    mut theta: [f64; N],
    allowed: [bool; N],
    (trace_scale, residual_scale): ([f64; N], f64),
) -> [f64; N] {
    let mut active = allowed;
    for k in 0..N {
        if !allowed[k] {
            theta[k] = 0.0;
        }
    }
    for _ in 0..SCORING_ITERATIONS {
        let mut score = nalgebra::SVector::<f64, N>::zeros();
        let mut fisher = nalgebra::SMatrix::<f64, N, N>::zeros();
        for (r, v) in parts {
            let cov: Mat6 = (0..N).map(|k| v[k] * theta[k]).sum();
            let p = information_of(&cov);
            let u = p * r;
            let pv: [Mat6; N] = std::array::from_fn(|k| p * v[k]);
            for k in 0..N {
                score[k] += 0.5 * (u.dot(&(v[k] * u)) - pv[k].trace());
                for l in k..N {
                    let f = 0.5 * (pv[k] * pv[l]).trace();
                    fisher[(k, l)] += f;
                    if l != k {
                        fisher[(l, k)] += f;
                    }
                }
            }
        }
        // Active set: a component at zero whose score points further down stays there (its
        // row is dropped from the system); one whose score points up rejoins.
        for k in 1..N {
            if theta[k] == 0.0 && score[k] > 0.0 && allowed[k] {
                active[k] = true;
            }
        }
        let idx: Vec<usize> = (0..N).filter(|&k| active[k]).collect();
        let reduced =
            nalgebra::DMatrix::from_fn(idx.len(), idx.len(), |a, b| fisher[(idx[a], idx[b])]);
        let rhs = nalgebra::DVector::from_fn(idx.len(), |a, _| score[idx[a]]);
        let Some(step) = reduced.try_inverse().map(|f| f * rhs) else {
            break;
        };
        let old = theta;
        // A scoring step is a Newton step on the likelihood with the expected Hessian: far
        // from the optimum it can overshoot into a region where it never comes back (seen: a
        // variance factor of 0 and 2.8 deg of "unmodelled" noise on residuals of 0.23 deg).
        // Halve it until the likelihood does not fall.
        let before = log_likelihood(parts, &old);
        let mut scale = 1.0;
        for _ in 0..STEP_HALVINGS {
            let mut trial = old;
            let mut trial_active = active;
            for (a, &k) in idx.iter().enumerate() {
                let next = old[k] + scale * step[a];
                if next > 0.0 || k == 0 {
                    trial[k] = next;
                } else {
                    trial[k] = 0.0;
                    trial_active[k] = false;
                }
            }
            trial[0] = trial[0].max(1e-12);
            if log_likelihood(parts, &trial) >= before - 1e-9 * before.abs() {
                theta = trial;
                active = trial_active;
                break;
            }
            scale *= 0.5;
        }
        // Converged when no component moves the residual variance by a millionth.
        let change = (0..N)
            .map(|k| (theta[k] - old[k]).abs() * trace_scale[k] / residual_scale)
            .fold(0.0, f64::max);
        if change < 1e-6 {
            break;
        }
    }
    theta
}
