//! The seed's evaluation: how far `A_i X B_i^-1 X^-1` is from the identity, as root mean
//! square of its rotation [rad] and translation [m], unweighted and weighted by each pair's
//! inverse residual variance.

use crate::noise::NoiseModel;
use crate::residual::{residual, PairData, XData};
use lidarcal_core::result::LoopStats;
use lidarcal_core::Pose;

/// Per-pair `(translation, rotation)` mean residual variances under `model` at `a_from_b`:
/// the weights of the weighted RMSE.
pub fn pair_variances(pairs: &[&PairData], a_from_b: &Pose, model: &NoiseModel) -> Vec<(f64, f64)> {
    let x = XData::new(a_from_b);
    pairs
        .iter()
        .map(|p| {
            let r = residual(p, &x);
            let cov = model.residual_covariance(p, &x, &r);
            (
                (cov[(0, 0)] + cov[(1, 1)] + cov[(2, 2)]) / 3.0,
                (cov[(3, 3)] + cov[(4, 4)] + cov[(5, 5)]) / 3.0,
            )
        })
        .collect()
}

/// Loop statistics of `a_from_b` over `pairs`, with the per-pair variances of
/// [`pair_variances`].
pub fn loop_stats(pairs: &[&PairData], a_from_b: &Pose, variances: &[(f64, f64)]) -> LoopStats {
    let x = XData::new(a_from_b);
    let (mut sr, mut st, mut wr, mut wt, mut swr, mut swt) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (p, &(var_t, var_r)) in pairs.iter().zip(variances) {
        let r = residual(p, &x);
        let (er, et) = (
            r.fixed_rows::<3>(3).norm_squared(),
            r.fixed_rows::<3>(0).norm_squared(),
        );
        let (w_r, w_t) = (1.0 / var_r.max(1e-30), 1.0 / var_t.max(1e-30));
        sr += er;
        st += et;
        wr += w_r * er;
        wt += w_t * et;
        swr += w_r;
        swt += w_t;
    }
    let n = pairs.len().max(1) as f64;
    LoopStats {
        rmse_rot_rad: (sr / n).sqrt(),
        rmse_trans_m: (st / n).sqrt(),
        weighted_rmse_rot: if swr > 0.0 { (wr / swr).sqrt() } else { 0.0 },
        weighted_rmse_trans: if swt > 0.0 { (wt / swt).sqrt() } else { 0.0 },
    }
}
