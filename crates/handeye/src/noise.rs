//! The noise model of the motions and the per-pair weights it implies.
//!
//! When covariance files are given, each motion carries its own 6x6 covariance `C`, and the
//! motion's error is modelled as `f C + g D + diag(u_t^2 I, u_r^2 I)`: a global variance
//! factor `f` (the given covariances too optimistic or pessimistic as a whole), a drift
//! factor `g` on the compounded covariance `D` of the steps a map-anchored motion spans (the
//! slow drift of the odometry's map; `D` is absent otherwise), plus an isotropic part
//! the covariances do not model (an odometry's Hessian sees the scan's noise, not the map's
//! own error or a wrong deskew; measured on the simulated tunnel, its pitch error was 2.5x
//! the stated one while its weak roll was stated right). The four are variance components,
//! estimated by maximum likelihood on the residuals (Fisher scoring, see
//! [`crate::components`]); when the covariances are right, `u` comes out near zero.
//! Without them, both sensors
//! are assumed to have the same isotropic per-motion noise, `S = diag(s_t^2 I, s_r^2 I)`,
//! whose two levels are estimated from the residuals by the method of moments: with
//! `M_r`, `M_t` the residual covariances per unit rotation and translation variance,
//! `E|r_r|^2 = s_r^2 tr(M_r,rr)` and `E|r_t|^2 = s_r^2 tr(M_r,tt) + s_t^2 tr(M_t,tt)`.

use crate::residual::{noise_jacobians, residual, PairData, XData};
use lidarcal_core::{Mat3, Mat6, Vec6};

/// Median of chi-square with 3 degrees of freedom, divided by 3.
const CHI2_3_MEDIAN_PER_DOF: f64 = 2.365_973_884 / 3.0;
/// Median of chi-square with 6 degrees of freedom.
const CHI2_6_MEDIAN: f64 = 5.348_120_627;
/// Floor on estimated standard deviations, so that weights stay finite on exact data.
const MIN_STD: f64 = 1e-9;

/// How each motion's covariance is obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NoiseModel {
    /// Per-motion covariances were given; `variance_factor` scales them, and an isotropic
    /// part they do not model is added to every motion of both sensors.
    Given {
        /// Estimated `sigma_0^2` (1 when the given covariances are right).
        variance_factor: f64,
        /// Estimated factor of the drift covariances (0 when none are given, or when the
        /// residuals show no drift).
        drift_factor: f64,
        /// Unmodelled rotation noise per motion [rad] (0 when the covariances are right).
        extra_rot_std_rad: f64,
        /// Unmodelled translation noise per motion [m].
        extra_trans_std_m: f64,
    },
    /// Isotropic noise shared by both sensors, estimated from the residuals.
    Isotropic {
        /// Per-motion rotation noise [rad].
        rot_std_rad: f64,
        /// Per-motion translation noise [m].
        trans_std_m: f64,
    },
}

impl NoiseModel {
    fn isotropic(rot: f64, trans: f64) -> Mat6 {
        let (r2, t2) = (rot * rot, trans * trans);
        Mat6::from_diagonal(&Vec6::new(t2, t2, t2, r2, r2, r2))
    }

    /// Given covariances scaled by `variance_factor`, nothing added.
    pub fn given(variance_factor: f64) -> Self {
        Self::Given {
            variance_factor,
            drift_factor: 0.0,
            extra_rot_std_rad: 0.0,
            extra_trans_std_m: 0.0,
        }
    }

    /// The same model with the variance factor of given covariances raised to 1 if below:
    /// what the data may not make more optimistic than the covariances state.
    pub fn not_below_given(&self) -> Self {
        match *self {
            Self::Given {
                variance_factor,
                drift_factor,
                extra_rot_std_rad,
                extra_trans_std_m,
            } => Self::Given {
                variance_factor: variance_factor.max(1.0),
                drift_factor,
                extra_rot_std_rad,
                extra_trans_std_m,
            },
            iso => iso,
        }
    }

    /// The jitter of each sensor's motion over pair `p` (the model's covariance without the
    /// drift over the pair): `(a, b)`.
    pub fn motion_jitter(&self, p: &PairData) -> (Mat6, Mat6) {
        match *self {
            Self::Given {
                variance_factor,
                extra_rot_std_rad,
                extra_trans_std_m,
                ..
            } => {
                let extra = Self::isotropic(extra_rot_std_rad, extra_trans_std_m);
                let part =
                    |c: Option<Mat6>| c.unwrap_or_else(Mat6::zeros) * variance_factor + extra;
                (part(p.cov_a), part(p.cov_b))
            }
            Self::Isotropic {
                rot_std_rad,
                trans_std_m,
            } => {
                let s = Self::isotropic(rot_std_rad, trans_std_m);
                (s, s)
            }
        }
    }

    /// Covariance of the residual of pair `p` at `x`.
    pub fn residual_covariance(&self, p: &PairData, x: &XData, r: &Vec6) -> Mat6 {
        let (ja, jb) = noise_jacobians(p, x, r);
        let (sa, sb) = match *self {
            Self::Given {
                variance_factor,
                drift_factor,
                extra_rot_std_rad,
                extra_trans_std_m,
            } => {
                let extra = Self::isotropic(extra_rot_std_rad, extra_trans_std_m);
                let part = |c: Option<Mat6>, d: Option<Mat6>| {
                    let mut s = c.unwrap_or_else(Mat6::zeros) * variance_factor + extra;
                    if let (Some(d), true) = (d, drift_factor > 0.0) {
                        s += d * drift_factor;
                    }
                    s
                };
                (part(p.cov_a, p.drift_a), part(p.cov_b, p.drift_b))
            }
            Self::Isotropic {
                rot_std_rad,
                trans_std_m,
            } => {
                let s = Self::isotropic(rot_std_rad, trans_std_m);
                (s, s)
            }
        };
        sandwich_a(&ja, &sa) + sandwich_b(&jb, &sb)
    }
}

fn block(m: &Mat6, r: usize, c: usize) -> Mat3 {
    m.fixed_view::<3, 3>(r, c).into()
}

fn assemble(tt: &Mat3, tr: &Mat3, rr: &Mat3) -> Mat6 {
    let mut out = Mat6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(tt);
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(tr);
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr.transpose());
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(rr);
    out
}

/// `J S J^T` for `J = [[P, Q], [0, U]]` (the structure of `dr/d(A)`), `S` symmetric.
fn sandwich_a(j: &Mat6, s: &Mat6) -> Mat6 {
    let (p, q, u) = (block(j, 0, 0), block(j, 0, 3), block(j, 3, 3));
    let (s11, s12, s22) = (block(s, 0, 0), block(s, 0, 3), block(s, 3, 3));
    let top = p * s11 + q * s12.transpose(); // rows of J S, first block column
    let top2 = p * s12 + q * s22; // second block column
    let tt = top * p.transpose() + top2 * q.transpose();
    let tr = top2 * u.transpose();
    let rr = u * s22 * u.transpose();
    assemble(&tt, &tr, &rr)
}

/// `J S J^T` for block-diagonal `J = [[P, 0], [0, U]]` (the structure of `dr/d(B)`).
fn sandwich_b(j: &Mat6, s: &Mat6) -> Mat6 {
    let (p, u) = (block(j, 0, 0), block(j, 3, 3));
    let (s11, s12, s22) = (block(s, 0, 0), block(s, 0, 3), block(s, 3, 3));
    assemble(
        &(p * s11 * p.transpose()),
        &(p * s12 * u.transpose()),
        &(u * s22 * u.transpose()),
    )
}

/// Inverse of a covariance, regularised if it is not positive definite.
pub fn information_of(cov: &Mat6) -> Mat6 {
    if let Some(ch) = cov.cholesky() {
        return ch.inverse();
    }
    let scale = cov.diagonal().max().max(1e-30);
    let jittered = cov + Mat6::identity() * (scale * 1e-9);
    jittered
        .cholesky()
        .map_or_else(|| Mat6::identity() / scale, |c| c.inverse())
}

/// Per-pair information matrices (inverse residual covariances) at `x`.
pub fn weights(pairs: &[&PairData], x: &XData, model: &NoiseModel) -> Vec<Mat6> {
    pairs
        .iter()
        .map(|p| {
            let r = residual(p, x);
            information_of(&model.residual_covariance(p, x, &r))
        })
        .collect()
}

/// Unit-variance residual covariances of one pair: `(M_r, M_t)`.
pub(crate) fn unit_covariances(p: &PairData, x: &XData, r: &Vec6) -> (Mat6, Mat6) {
    let (ja, jb) = noise_jacobians(p, x, r);
    let (ja_t, ja_r) = (ja.fixed_columns::<3>(0), ja.fixed_columns::<3>(3));
    let (jb_t, jb_r) = (jb.fixed_columns::<3>(0), jb.fixed_columns::<3>(3));
    let m_r = ja_r * ja_r.transpose() + jb_r * jb_r.transpose();
    let m_t = ja_t * ja_t.transpose() + jb_t * jb_t.transpose();
    (m_r, m_t)
}

fn trace3(m: &Mat6, start: usize) -> f64 {
    (start..start + 3).map(|i| m[(i, i)]).sum()
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Estimate the isotropic model from the pairs in `used`.
///
/// `robust` uses medians (for a first estimate with outliers still present); otherwise
/// means, corrected for the six estimated parameters.
pub fn estimate_isotropic(
    pairs: &[&PairData],
    used: &[usize],
    x: &XData,
    robust: bool,
) -> NoiseModel {
    let mut rot_ratio = Vec::with_capacity(used.len());
    let mut stats = Vec::with_capacity(used.len());
    for &i in used {
        let r = residual(pairs[i], x);
        let (m_r, m_t) = unit_covariances(pairs[i], x, &r);
        let (rr2, rt2) = (
            r.fixed_rows::<3>(3).norm_squared(),
            r.fixed_rows::<3>(0).norm_squared(),
        );
        let (tr_rr, tr_rt, tr_tt) = (trace3(&m_r, 3), trace3(&m_r, 0), trace3(&m_t, 0));
        rot_ratio.push(rr2 / tr_rr.max(1e-30));
        stats.push((rr2, rt2, tr_rr, tr_rt, tr_tt));
    }
    let n = used.len() as f64;
    let dof = if n > 1.0 { n / (n - 1.0) } else { 1.0 };
    let rot_var = if robust {
        median(&mut rot_ratio) / CHI2_3_MEDIAN_PER_DOF
    } else {
        dof * stats.iter().map(|s| s.0).sum::<f64>()
            / stats.iter().map(|s| s.2).sum::<f64>().max(1e-30)
    };
    let trans_var = if robust {
        let mut t: Vec<f64> = stats
            .iter()
            .map(|s| (s.1 - rot_var * s.3) / s.4.max(1e-30))
            .collect();
        median(&mut t) / CHI2_3_MEDIAN_PER_DOF
    } else {
        let sum = |f: fn(&(f64, f64, f64, f64, f64)) -> f64| stats.iter().map(f).sum::<f64>();
        (dof * sum(|s| s.1) - rot_var * sum(|s| s.3)) / sum(|s| s.4).max(1e-30)
    };
    NoiseModel::Isotropic {
        rot_std_rad: rot_var.max(0.0).sqrt().max(MIN_STD),
        trans_std_m: trans_var.max(0.0).sqrt().max(MIN_STD),
    }
}

/// Estimate the variance factor of given covariances from the squared Mahalanobis residuals.
pub fn estimate_variance_factor(chi2: &[f64], robust: bool) -> f64 {
    if chi2.is_empty() {
        return 1.0;
    }
    let factor = if robust {
        median(&mut chi2.to_vec()) / CHI2_6_MEDIAN
    } else {
        let n = chi2.len() as f64;
        chi2.iter().sum::<f64>() / (6.0 * n - 6.0).max(1.0)
    };
    factor.max(1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::residual::{noise_jacobians, residual, PairData, XData};
    use lidarcal_core::{se3, MotionPair};

    #[test]
    fn structured_sandwich_matches_dense() {
        let x = se3::exp(&Vec6::new(0.3, -0.2, 0.5, 0.4, -0.1, 0.8));
        let a = se3::exp(&Vec6::new(0.7, 0.1, -0.4, 0.2, -0.5, 0.84));
        let b = x.inverse() * a * x * se3::exp(&Vec6::new(0.01, 0.0, 0.02, 0.003, -0.002, 0.001));
        let s = Mat6::from_fn(|r, c| {
            if r == c {
                1.0 + r as f64
            } else {
                0.1 * (r + c) as f64
            }
        });
        let p = PairData::new(&MotionPair {
            t0_s: 0.0,
            t1_s: 1.0,
            a_motion: a,
            b_motion: b,
            a_covariance: Some(s),
            b_covariance: Some(s * 2.0),
            a_drift_covariance: None,
            b_drift_covariance: None,
            b_rate: None,
            b_rate_noise_gain: None,
        });
        let xd = XData::new(&x);
        let r = residual(&p, &xd);
        let (ja, jb) = noise_jacobians(&p, &xd, &r);
        let dense = ja * s * ja.transpose() + jb * (s * 2.0) * jb.transpose();
        let fast = NoiseModel::given(1.0).residual_covariance(&p, &xd, &r);
        assert!((dense - fast).norm() < 1e-12 * dense.norm());
    }
}
