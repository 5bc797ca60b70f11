//! Sample consensus over motion pairs (in the spirit of ethz-asl/hand_eye_calibration's
//! RANSAC with a screw-congruence test).
//!
//! Screw congruence (Chen 1991): A and B are conjugate, so their rotation angles and their
//! translations along the screw axis agree, `theta_A = theta_B`, `t_A . k_A = t_B . k_B`,
//! whatever X is. Pairs failing it cannot be inliers and are never sampled. A hypothesis is
//! made from three congruent pairs (Procrustes rotation and least-squares translation, then a
//! few unweighted Gauss-Newton steps on those three pairs, which also fixes the rotation about
//! a common axis when the axes are parallel, as in planar motion), scored by the least median
//! of squared residuals over a fixed subset of pairs (no noise level needed), and the best one
//! is refined on the better half of the pairs.

use crate::closed_form::{park::procrustes_rotation, pose_from, translation::solve_translation};
use crate::mle::{full_basis, refine};
pub use crate::params::ConsensusParams;
use crate::params::{Kernel, LmParams};
use crate::residual::{residual, PairData, XData};
use lidarcal_core::{so3, Mat6, Pose, Vec3, Vec6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Directions with less than this fraction of the largest information are not moved by the
/// consensus refinement: they keep the regularised closed-form value (towards zero
/// translation), so that a direction the motion barely sees gets a defined initial guess
/// rather than noise.
const CONSENSUS_TRUNCATION: f64 = 1e-4;

/// Most pairs the final refit of the consensus uses.
const REFIT_MAX_PAIRS: usize = 1000;

/// Whether a pair passes the screw-congruence test.
pub fn screw_congruent(p: &PairData, params: &ConsensusParams) -> bool {
    let (ka, kb) = (so3::log_matrix(&p.ra), so3::log_matrix(&p.rb));
    let angle_ok = (ka.norm() - kb.norm()).abs() <= params.screw_angle_tol_deg.to_radians();
    let axis = |k: &Vec3| {
        if k.norm() > 1e-12 {
            k.normalize()
        } else {
            Vec3::zeros()
        }
    };
    let pitch_ok = (p.ta.dot(&axis(&ka)) - p.tb.dot(&axis(&kb))).abs() <= params.screw_pitch_tol_m;
    angle_ok && pitch_ok
}

fn hypothesis(pairs: &[&PairData], params: &ConsensusParams) -> Option<Pose> {
    let r = procrustes_rotation(pairs)?;
    let t = solve_translation(pairs, &r, params.translation_ridge)?;
    let start = pose_from(&r, &t);
    // Unweighted: rotation residuals scaled to metres by score_length_m.
    let l2 = params.score_length_m * params.score_length_m;
    let w = vec![Mat6::from_diagonal(&Vec6::new(1.0, 1.0, 1.0, l2, l2, l2)); pairs.len()];
    let lm = LmParams {
        max_iterations: 15,
        truncation: CONSENSUS_TRUNCATION,
        ..Default::default()
    };
    let out = refine(pairs, &w, &start, &full_basis(), Kernel::None, &lm);
    Some(out.a_from_b)
}

fn scores(all: &[PairData], subset: &[usize], x: &Pose, length: f64) -> Vec<f64> {
    let xd = XData::new(x);
    subset
        .iter()
        .map(|&i| {
            let r = residual(&all[i], &xd);
            r.fixed_rows::<3>(0).norm_squared()
                + length * length * r.fixed_rows::<3>(3).norm_squared()
        })
        .collect()
}

fn median_of(mut v: Vec<f64>) -> f64 {
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// The consensus estimate of `a_from_b` from the informative pairs `candidates` (indices into
/// `all`), scored on all pairs in `scored`. `None` when no two congruent pairs have
/// separated axes.
pub fn consensus(
    all: &[PairData],
    candidates: &[usize],
    scored: &[usize],
    params: &ConsensusParams,
) -> Option<Pose> {
    let congruent: Vec<usize> = candidates
        .iter()
        .copied()
        .filter(|&i| screw_congruent(&all[i], params))
        .collect();
    let pool = if congruent.len() >= 3 {
        congruent
    } else {
        candidates.to_vec()
    };
    let step = (scored.len() as f64 / params.score_subset as f64).max(1.0);
    let subset: Vec<usize> = (0..scored.len().min(params.score_subset))
        .map(|k| scored[(k as f64 * step) as usize])
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(f64, Pose)> = None;
    let mut tries = 0;
    let mut made = 0;
    while made < params.hypotheses && tries < params.hypotheses * 20 && pool.len() >= 3 {
        tries += 1;
        let (i, j, k) = (
            rng.gen_range(0..pool.len()),
            rng.gen_range(0..pool.len()),
            rng.gen_range(0..pool.len()),
        );
        if i == j || j == k || i == k {
            continue;
        }
        made += 1;
        let Some(x) = hypothesis(&[&all[pool[i]], &all[pool[j]], &all[pool[k]]], params) else {
            continue;
        };
        let score = median_of(scores(all, &subset, &x, params.score_length_m));
        if best.as_ref().is_none_or(|(s, _)| score < *s) {
            best = Some((score, x));
        }
    }
    let (_, x) = best?;
    refit_on_better_half(all, candidates, &x, params)
}

/// Refit the closed form on the candidates whose residual is at most the median.
fn refit_on_better_half(
    all: &[PairData],
    candidates: &[usize],
    x: &Pose,
    params: &ConsensusParams,
) -> Option<Pose> {
    let s = scores(all, candidates, x, params.score_length_m);
    let med = median_of(s.clone());
    let good: Vec<&PairData> = candidates
        .iter()
        .zip(&s)
        .filter(|(_, v)| **v <= med)
        .map(|(&i, _)| &all[i])
        .collect::<Vec<_>>();
    // An initial guess needs no more than REFIT_MAX_PAIRS pairs (evenly spaced).
    let step = (good.len() as f64 / REFIT_MAX_PAIRS as f64).max(1.0);
    let good: Vec<&PairData> = (0..good.len().min(REFIT_MAX_PAIRS))
        .map(|k| good[(k as f64 * step) as usize])
        .collect();
    let l2 = params.score_length_m * params.score_length_m;
    let w = vec![Mat6::from_diagonal(&Vec6::new(1.0, 1.0, 1.0, l2, l2, l2)); good.len()];
    let lm = LmParams {
        max_iterations: 8,
        truncation: CONSENSUS_TRUNCATION,
        ..Default::default()
    };
    Some(refine(&good, &w, x, &full_basis(), Kernel::None, &lm).a_from_b)
}
