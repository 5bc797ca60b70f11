//! The hand-eye residual of one motion pair and its analytic Jacobians.
//!
//! With `A = a0_from_a1`, `B = b0_from_b1` and `X = a_from_b`, the pair residual is
//! (translation first, as everywhere in lidarcal)
//!
//! ```text
//! r_t = R_A t_X + t_A - R_X t_B - t_X
//! r_r = Log(R_A R_X R_B^T R_X^T)
//! ```
//!
//! which is zero when `A X = X B`. Perturbations are on the right: `X Exp(d)`,
//! `A Exp(e_a)`, `B Exp(e_b)`, with `d = [d_rho; d_theta]` (so `t_X + R_X d_rho` to first
//! order). The Jacobians (`J_l^-1` is the inverse left Jacobian of SO(3) at `r_r`):
//!
//! ```text
//! dr_t/d(d_rho)   = (R_A - I) R_X          dr_t/d(d_theta) = R_X [t_B]x
//! dr_r/d(d_rho)   = 0                      dr_r/d(d_theta) = J_l^-1 R_A R_X (I - R_B^T)
//! dr_t/d(rho_a)   = R_A                    dr_t/d(phi_a)   = -R_A [t_X]x
//! dr_r/d(rho_a)   = 0                      dr_r/d(phi_a)   = J_l^-1 R_A
//! dr_t/d(rho_b)   = -R_X R_B               dr_t/d(phi_b)   = 0
//! dr_r/d(rho_b)   = 0                      dr_r/d(phi_b)   = -J_l^-1 R_A R_X
//! ```
//!
//! All six blocks are checked against central differences in the tests below.

use lidarcal_core::{so3, Mat3, Mat6, MotionPair, Pose, Vec3, Vec6};

/// A motion pair prepared for fast evaluation (rotation matrices precomputed).
#[derive(Clone, Debug)]
pub struct PairData {
    /// Rotation of `a0_from_a1`.
    pub ra: Mat3,
    /// Translation of `a0_from_a1` [m].
    pub ta: Vec3,
    /// Rotation of `b0_from_b1`.
    pub rb: Mat3,
    /// Translation of `b0_from_b1` [m].
    pub tb: Vec3,
    /// Covariance of a right perturbation of A, if known.
    pub cov_a: Option<Mat6>,
    /// Covariance of a right perturbation of B, if known.
    pub cov_b: Option<Mat6>,
    /// Shape of A's drift over the pair (see [`MotionPair::a_drift_covariance`]), if known.
    pub drift_a: Option<Mat6>,
    /// Shape of B's drift over the pair.
    pub drift_b: Option<Mat6>,
    /// How B changes with b's clock offset (see [`MotionPair::b_rate`]), if computed.
    pub rate_b: Option<Vec6>,
    /// The rate's noise per unit of b's motion noise (see [`MotionPair::b_rate_noise_gain`]).
    pub rate_noise_gain_b: Option<f64>,
    /// Start of the pair's motion [s].
    pub t0_s: f64,
    /// End of the pair's motion [s].
    pub t1_s: f64,
}

impl PairData {
    /// Prepare a pair.
    pub fn new(pair: &MotionPair) -> Self {
        Self {
            ra: pair.a_motion.rotation.to_rotation_matrix().into_inner(),
            ta: pair.a_motion.translation.vector,
            rb: pair.b_motion.rotation.to_rotation_matrix().into_inner(),
            tb: pair.b_motion.translation.vector,
            cov_a: pair.a_covariance,
            cov_b: pair.b_covariance,
            drift_a: pair.a_drift_covariance,
            drift_b: pair.b_drift_covariance,
            rate_b: pair.b_rate,
            rate_noise_gain_b: pair.b_rate_noise_gain,
            t0_s: pair.t0_s,
            t1_s: pair.t1_s,
        }
    }

    /// Rotation angle of A [rad].
    pub fn angle_a(&self) -> f64 {
        rotation_angle(&self.ra)
    }

    /// Rotation angle of B [rad].
    pub fn angle_b(&self) -> f64 {
        rotation_angle(&self.rb)
    }
}

/// Rotation angle of a rotation matrix [rad], robust over `[0, pi]`.
pub fn rotation_angle(r: &Mat3) -> f64 {
    let s = so3::vee(r).norm();
    let c = 0.5 * (r.trace() - 1.0);
    s.atan2(c)
}

/// The extrinsic as matrices, computed once per evaluation.
#[derive(Clone, Copy, Debug)]
pub struct XData {
    /// Rotation of `a_from_b`.
    pub r: Mat3,
    /// Translation of `a_from_b` [m].
    pub t: Vec3,
}

impl XData {
    /// From a pose.
    pub fn new(a_from_b: &Pose) -> Self {
        Self {
            r: a_from_b.rotation.to_rotation_matrix().into_inner(),
            t: a_from_b.translation.vector,
        }
    }
}

/// The residual `[r_t; r_r]`.
pub fn residual(p: &PairData, x: &XData) -> Vec6 {
    let rt = p.ra * x.t + p.ta - x.r * p.tb - x.t;
    let rr = so3::log_matrix(&(p.ra * x.r * p.rb.transpose() * x.r.transpose()));
    Vec6::new(rt.x, rt.y, rt.z, rr.x, rr.y, rr.z)
}

/// The residual and its Jacobian with respect to a right perturbation of X.
pub fn residual_and_jacobian(p: &PairData, x: &XData) -> (Vec6, Mat6) {
    let r = residual(p, x);
    let jli = so3::left_jacobian_inverse(&r.fixed_rows::<3>(3).into_owned());
    let mut j = Mat6::zeros();
    let rarx = p.ra * x.r;
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(rarx - x.r));
    j.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(x.r * so3::hat(&p.tb)));
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(jli * (rarx - rarx * p.rb.transpose())));
    (r, j)
}

/// Jacobians of the residual with respect to right perturbations of A and of B.
pub fn noise_jacobians(p: &PairData, x: &XData, r: &Vec6) -> (Mat6, Mat6) {
    let jli = so3::left_jacobian_inverse(&r.fixed_rows::<3>(3).into_owned());
    let mut ja = Mat6::zeros();
    ja.fixed_view_mut::<3, 3>(0, 0).copy_from(&p.ra);
    ja.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-p.ra * so3::hat(&x.t)));
    ja.fixed_view_mut::<3, 3>(3, 3).copy_from(&(jli * p.ra));
    let mut jb = Mat6::zeros();
    let rarx = p.ra * x.r;
    jb.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-x.r * p.rb));
    jb.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-jli * rarx));
    (ja, jb)
}

/// Covariance of the residual, `J_a S_a J_a^T + J_b S_b J_b^T`.
pub fn propagated_covariance(p: &PairData, x: &XData, r: &Vec6, s_a: &Mat6, s_b: &Mat6) -> Mat6 {
    let (ja, jb) = noise_jacobians(p, x, r);
    ja * s_a * ja.transpose() + jb * s_b * jb.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::se3;

    fn pair(a: Pose, b: Pose) -> PairData {
        PairData::new(&MotionPair {
            t0_s: 0.0,
            t1_s: 1.0,
            a_motion: a,
            b_motion: b,
            a_covariance: None,
            b_covariance: None,
            a_drift_covariance: None,
            b_drift_covariance: None,
            b_rate: None,
            b_rate_noise_gain: None,
        })
    }

    fn numeric(f: impl Fn(&Vec6) -> Vec6) -> Mat6 {
        let h = 1e-6;
        let mut m = Mat6::zeros();
        for k in 0..6 {
            let mut d = Vec6::zeros();
            d[k] = h;
            m.set_column(k, &((f(&d) - f(&-d)) / (2.0 * h)));
        }
        m
    }

    fn cases() -> Vec<(Pose, Pose, Pose)> {
        let x = se3::exp(&Vec6::new(0.3, -0.2, 0.5, 0.4, -0.1, 0.8));
        let mut out = Vec::new();
        for angle in [1e-6, 0.05, 1.0, 3.1] {
            let a = se3::exp(&Vec6::new(
                0.7,
                0.1,
                -0.4,
                0.2 * angle,
                -0.5 * angle,
                0.84 * angle,
            ));
            // Slightly inconsistent B so the residual is not zero.
            let b_true = x.inverse() * a * x;
            let b = b_true * se3::exp(&Vec6::new(0.01, -0.02, 0.005, 0.003, 0.002, -0.004));
            out.push((a, b, x));
        }
        out
    }

    #[test]
    fn jacobian_wrt_x_matches_central_differences() {
        for (a, b, x) in cases() {
            let p = pair(a, b);
            let (_, j) = residual_and_jacobian(&p, &XData::new(&x));
            let num = numeric(|d| residual(&p, &XData::new(&(x * se3::exp(d)))));
            assert!((num - j).norm() < 1e-6, "\n{num}\n{j}");
        }
    }

    #[test]
    fn noise_jacobians_match_central_differences() {
        for (a, b, x) in cases() {
            let xd = XData::new(&x);
            let p = pair(a, b);
            let r = residual(&p, &xd);
            let (ja, jb) = noise_jacobians(&p, &xd, &r);
            let num_a = numeric(|e| residual(&pair(a * se3::exp(e), b), &xd));
            let num_b = numeric(|e| residual(&pair(a, b * se3::exp(e)), &xd));
            assert!((num_a - ja).norm() < 1e-6, "\n{num_a}\n{ja}");
            assert!((num_b - jb).norm() < 1e-6, "\n{num_b}\n{jb}");
        }
    }

    #[test]
    fn residual_is_zero_on_consistent_pairs() {
        let x = se3::exp(&Vec6::new(0.3, -0.2, 0.5, 0.4, -0.1, 0.8));
        let a = se3::exp(&Vec6::new(0.7, 0.1, -0.4, 0.2, -0.5, 0.84));
        let p = pair(a, x.inverse() * a * x);
        assert!(residual(&p, &XData::new(&x)).norm() < 1e-14);
        assert!((rotation_angle(&p.ra) - a.rotation.angle()).abs() < 1e-12);
    }
}
