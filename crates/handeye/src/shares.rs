//! Each motion pair's share of the joint normal equations of the extrinsic and b's clock
//! offset, for estimates over parts of a recording (the mount over time, a change of it).
//!
//! The shares are taken with the whole recording's noise model and inliers, at its solution's
//! pair weights (the residual's covariance propagated through the whole's extrinsic: a part's
//! estimate differs from it by a degree at most, which changes the weights by a part in
//! fifty), so that the parts' systems add up to the whole's. A part's estimate is then a few
//! Gauss-Newton steps of [`PairShares::system`] from the whole's, each at the part's current
//! extrinsic and offset.
//!
//! The offset enters as in [`crate::time_offset`]: the pairs were formed at the offset `d`,
//! and at `d + e` a pair's residual moves by `J_b v e`. Its information is counted beyond what
//! the rates' own noise gives (a robot at constant velocity shows none), and every share is
//! divided by the whole's correlation inflation squared (overlapping pairs' residuals are
//! correlated in time, which the whole's HAC covariance measured).

use crate::mle::mahalanobis_sq;
use crate::noise::weights;
use crate::params::{HandEyeParams, Kernel, Method};
use crate::residual::{noise_jacobians, residual_and_jacobian, PairData, XData};
use crate::solve::HandEyeSolution;
use lidarcal_core::{Mat6, Mat7, MotionPair, Pose, Vec6, Vec7};

/// The inlier pairs of a solution, ready to be summed over any part of the recording.
#[derive(Clone, Debug)]
pub struct PairShares {
    data: Vec<PairData>,
    weights: Vec<Mat6>,
    /// What the rates' own noise puts into each pair's offset information (before the
    /// kernel's weight).
    rate_noise: Vec<f64>,
    kernel: Kernel,
    /// The whole's correlation inflation squared.
    inflation2: f64,
}

/// A part's normal equations: the Gauss-Newton step is `h^-1 b`.
#[derive(Clone, Debug, PartialEq)]
pub struct Normal {
    /// Information (x y z rx ry rz dt, right perturbation of the extrinsic).
    pub h: Mat7,
    /// `-J^T W r`.
    pub b: Vec7,
    /// Pairs in it.
    pub count: usize,
}

impl Normal {
    /// Nothing.
    pub fn zero() -> Self {
        Self {
            h: Mat7::zeros(),
            b: Vec7::zeros(),
            count: 0,
        }
    }

    /// The sum of two parts.
    pub fn add(&mut self, other: &Normal) {
        self.h += other.h;
        self.b += other.b;
        self.count += other.count;
    }
}

impl PairShares {
    /// The inlier pairs of `solution` (estimated from `pairs` with `params`).
    pub fn new(pairs: &[MotionPair], solution: &HandEyeSolution, params: &HandEyeParams) -> Self {
        let mut data: Vec<PairData> = solution
            .inliers
            .iter()
            .filter_map(|&i| pairs.get(i))
            .map(PairData::new)
            .collect();
        data.sort_by(|a, b| a.t0_s.total_cmp(&b.t0_s));
        let used: Vec<&PairData> = data.iter().collect();
        let xd = XData::new(&solution.a_from_b);
        let model = solution.noise.not_below_given();
        let weights = weights(&used, &xd, &model);
        let rate_noise = used
            .iter()
            .zip(&weights)
            .map(|(p, w)| {
                let (r, _) = residual_and_jacobian(p, &xd);
                let (_, jb) = noise_jacobians(p, &xd, &r);
                p.rate_noise_gain_b.map_or(0.0, |gain| {
                    let rate_cov = model.motion_jitter(p).1 * gain;
                    (jb.transpose() * w * jb).component_mul(&rate_cov).sum()
                })
            })
            .collect();
        let kernel = match params.method {
            Method::Mle => params.kernel,
            Method::ClosedForm(_) => Kernel::None,
        };
        Self {
            data,
            weights,
            rate_noise,
            kernel,
            inflation2: solution.correlation_inflation.max(1.0).powi(2),
        }
    }

    /// No pairs (evidence from elsewhere only).
    pub fn none() -> Self {
        Self {
            data: Vec::new(),
            weights: Vec::new(),
            rate_noise: Vec::new(),
            kernel: Kernel::None,
            inflation2: 1.0,
        }
    }

    /// How many pairs.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Each pair's span `(t0, t1)` on a's clock [s], in order of start.
    pub fn spans(&self) -> Vec<(f64, f64)> {
        self.data.iter().map(|p| (p.t0_s, p.t1_s)).collect()
    }

    /// The normal equations of the pairs `keep` selects (by index into [`PairShares::spans`])
    /// at the extrinsic `x` and the offset moved by `offset_step_s` from the pairs' own.
    pub fn system(&self, keep: impl Fn(usize) -> bool, x: &Pose, offset_step_s: f64) -> Normal {
        let xd = XData::new(x);
        let mut out = Normal::zero();
        for (i, (p, w)) in self.data.iter().zip(&self.weights).enumerate() {
            if !keep(i) {
                continue;
            }
            let (r0, jx) = residual_and_jacobian(p, &xd);
            let (_, jb) = noise_jacobians(p, &xd, &r0);
            let jd = p.rate_b.map_or_else(Vec6::zeros, |v| jb * v);
            let r = r0 + jd * offset_step_s;
            let k = self.kernel.weight(mahalanobis_sq(&r, w)) / self.inflation2;
            let mut j = nalgebra::SMatrix::<f64, 6, 7>::zeros();
            j.fixed_view_mut::<6, 6>(0, 0).copy_from(&jx);
            j.set_column(6, &jd);
            let wj = w * j * k;
            out.h += j.transpose() * wj;
            out.h[(6, 6)] -= (self.rate_noise[i] * k).min(out.h[(6, 6)].max(0.0));
            out.b -= wj.transpose() * r;
            out.count += 1;
        }
        out.h = (out.h + out.h.transpose()) * 0.5;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::HandEyeParams;
    use crate::solve::calibrate;
    use lidarcal_core::{se3, FramePair};

    /// Exact pairs of a rig turning about every axis, `x` their extrinsic.
    fn pairs(x: &Pose, n: usize) -> Vec<MotionPair> {
        (0..n)
            .map(|i| {
                let f = i as f64;
                let a = se3::exp(&Vec6::new(
                    0.3 + 0.1 * (0.7 * f).sin(),
                    0.1 * (1.3 * f).cos(),
                    0.05,
                    0.2 * (0.9 * f).sin(),
                    0.15 * (1.1 * f).cos(),
                    0.3 * (0.5 * f).sin(),
                ));
                let b = x.inverse() * a * x;
                MotionPair {
                    t0_s: f,
                    t1_s: f + 1.0,
                    a_motion: a,
                    b_motion: b,
                    a_covariance: None,
                    b_covariance: None,
                    a_drift_covariance: None,
                    b_drift_covariance: None,
                    b_rate: None,
                    b_rate_noise_gain: None,
                }
            })
            .collect()
    }

    /// A part's Gauss-Newton step from a wrong extrinsic lands on the part's own: the shares
    /// of the pairs after a mount moved find the moved mount from the whole's.
    #[test]
    fn a_part_finds_its_own_extrinsic_from_the_whole() {
        let before = se3::exp(&Vec6::new(0.2, -0.1, 0.3, 0.1, 0.2, 1.2));
        let after = before * se3::exp(&Vec6::new(0.005, 0.0, -0.004, 0.01, -0.008, 0.012));
        let mut all = pairs(&before, 60);
        for (i, p) in pairs(&after, 60).into_iter().enumerate().skip(30) {
            all[i] = p;
        }
        let frames = FramePair::new("a", "b");
        let params = HandEyeParams::default();
        let whole = calibrate(&all, &frames, None, &params).expect("solves");
        let shares = PairShares::new(&all, &whole, &params);
        assert_eq!(shares.len(), 60);
        let mut x = whole.a_from_b;
        for _ in 0..4 {
            let n = shares.system(|i| i >= 30, &x, 0.0);
            let h6: Mat6 = n.h.fixed_view::<6, 6>(0, 0).into_owned();
            let b6: Vec6 = n.b.fixed_rows::<6>(0).into_owned();
            let step = h6.cholesky().expect("determined").solve(&b6);
            x *= se3::exp(&step);
        }
        let error = se3::log(&(after.inverse() * x));
        assert!(error.norm() < 1e-6, "{error:?}");
    }
}
