//! Second-sensor cases: from a trajectory of sensor a and a known extrinsic
//! `X = a_from_b`, the true motions `A_i` of a between consecutive poses and
//! `B_i = X^-1 A_i X` of b; each measured motion is the true one perturbed as
//! `R Exp(phi)`, `t + rho` with `phi ~ N(0, s_r^2 I)`, `rho ~ N(0, s_t^2 I)`, independently for
//! a and b, and the two measured trajectories are the chains of the measured motions (the
//! protocol of `../shared/CONTEXT.md`).

use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{so3, Mat6, MotionPair, Pose, Trajectory, Vec3, Vec6};
use nalgebra::Translation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// How to make a case.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseParams {
    /// `lidar_a_from_lidar_b`.
    pub a_from_b: Pose,
    /// Per-step rotation noise [rad].
    pub rot_std_rad: f64,
    /// Per-step translation noise [m].
    pub trans_std_m: f64,
    /// Optional per-step multiplier of both noise levels (length = number of motions).
    pub noise_scale: Option<Vec<f64>>,
    /// Fraction of B's motions corrupted by extra error.
    pub outlier_fraction: f64,
    /// Extra rotation error of a corrupted motion [rad].
    pub outlier_rot_rad: f64,
    /// Extra translation error of a corrupted motion [m].
    pub outlier_trans_m: f64,
    /// Random seed.
    pub seed: u64,
}

impl Default for CaseParams {
    fn default() -> Self {
        Self {
            a_from_b: Pose::from_parts(
                Translation3::new(0.3, -0.2, 0.15),
                so3::exp(&Vec3::new(0.3, -0.4, 1.2)),
            ),
            rot_std_rad: 0.1f64.to_radians(),
            trans_std_m: 0.005,
            noise_scale: None,
            outlier_fraction: 0.0,
            outlier_rot_rad: 0.15,
            outlier_trans_m: 0.3,
            seed: 1,
        }
    }
}

/// A case with exact truth.
#[derive(Clone, Debug)]
pub struct HandEyeCase {
    /// Measured trajectory of a (`world_a_from_a`).
    pub a: Trajectory,
    /// Measured trajectory of b (`world_b_from_b`, re-based at the first pose).
    pub b: Trajectory,
    /// Measured motion pairs with their true covariances.
    pub pairs: Vec<MotionPair>,
    /// The noise-free motion pairs (for the Cramer-Rao bound), same covariances.
    pub true_pairs: Vec<MotionPair>,
    /// Indices of corrupted motions.
    pub corrupted: Vec<usize>,
}

fn gauss3(rng: &mut ChaCha8Rng, std: f64) -> Vec3 {
    Vec3::new(
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    ) * std
}

fn perturb(m: &Pose, rng: &mut ChaCha8Rng, rot: f64, trans: f64) -> Pose {
    let r = m.rotation * so3::exp(&gauss3(rng, rot));
    Pose::from_parts(
        Translation3::from(m.translation.vector + gauss3(rng, trans)),
        r,
    )
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vec3 {
    loop {
        let v = gauss3(rng, 1.0);
        if v.norm() > 1e-6 {
            return v.normalize();
        }
    }
}

fn chain(t: &[f64], motions: &[Pose]) -> Trajectory {
    let mut pose = Pose::identity();
    let mut poses = vec![StampedPose {
        t_s: t[0],
        world_from_sensor: pose,
    }];
    for (k, m) in motions.iter().enumerate() {
        pose *= m;
        poses.push(StampedPose {
            t_s: t[k + 1],
            world_from_sensor: pose,
        });
    }
    Trajectory { poses }
}

/// Make a case from the trajectory of sensor a (re-based at its first pose).
pub fn make_case(truth_a: &Trajectory, params: &CaseParams) -> HandEyeCase {
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let x = params.a_from_b;
    let t: Vec<f64> = truth_a.poses.iter().map(|p| p.t_s).collect();
    let n = t.len().saturating_sub(1);
    let (mut ma, mut mb, mut pairs, mut true_pairs, mut corrupted) =
        (vec![], vec![], vec![], vec![], vec![]);
    for k in 0..n {
        let a_true =
            truth_a.poses[k].world_from_sensor.inverse() * truth_a.poses[k + 1].world_from_sensor;
        let b_true = x.inverse() * a_true * x;
        let s = params.noise_scale.as_ref().map_or(1.0, |v| v[k]);
        let (sr, st) = (params.rot_std_rad * s, params.trans_std_m * s);
        let a_meas = perturb(&a_true, &mut rng, sr, st);
        let mut b_meas = perturb(&b_true, &mut rng, sr, st);
        if rng.gen::<f64>() < params.outlier_fraction {
            let r = b_meas.rotation * so3::exp(&(random_unit(&mut rng) * params.outlier_rot_rad));
            let tr = b_meas.translation.vector + random_unit(&mut rng) * params.outlier_trans_m;
            b_meas = Pose::from_parts(Translation3::from(tr), r);
            corrupted.push(k);
        }
        let cov = Mat6::from_diagonal(&Vec6::new(
            st * st,
            st * st,
            st * st,
            sr * sr,
            sr * sr,
            sr * sr,
        ));
        let pair = |a: Pose, b: Pose| MotionPair {
            t0_s: t[k],
            t1_s: t[k + 1],
            a_motion: a,
            b_motion: b,
            a_covariance: Some(cov),
            b_covariance: Some(cov),
            a_drift_covariance: None,
            b_drift_covariance: None,
            b_rate: None,
            b_rate_noise_gain: None,
        };
        pairs.push(pair(a_meas, b_meas));
        true_pairs.push(pair(a_true, b_true));
        ma.push(a_meas);
        mb.push(b_meas);
    }
    HandEyeCase {
        a: chain(&t, &ma),
        b: chain(&t, &mb),
        pairs,
        true_pairs,
        corrupted,
    }
}
