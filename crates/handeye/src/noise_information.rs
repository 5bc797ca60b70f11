//! What noise alone puts into the linearised hand-eye information, and the judged information
//! without it.
//!
//! The information `sum J^T W J` is computed at the measured motions. Where the motion is
//! weak, the measurement noise itself makes `J` nonzero: b's translation `t_B` enters the
//! Jacobian of the translation residual with respect to the extrinsic's rotation as
//! `R_X [t_B]x`, so the lateral noise of a robot driving straight "informs" the rotation about
//! its direction of travel, with a standard deviation that shrinks as the recording grows
//! though nothing was measured. The expected noise-only part, `E[[n]x^T R_X^T W_tt R_X [n]x]`
//! for `n` the noise of `t_B`, is computed per pair from the noise model; a direction whose
//! information is mostly that ([`NOISE_DOMINATED`]) is given none, and the others only their
//! signal share. (Rotations within their noise are already set to none, see `solve`.)

use crate::noise::NoiseModel;
use crate::residual::{PairData, XData};
use lidarcal_core::{so3, Mat3, Mat6, Vec3};
use nalgebra::{DMatrix, DVector};

/// A direction whose information is less than this fraction signal (the rest expected from
/// noise alone) counts as undetermined.
pub const NOISE_DOMINATED: f64 = 0.5;

/// Covariance of the noise of b's translation over pair `p` under `model` [m^2] (b's frame).
fn b_translation_noise(p: &PairData, model: &NoiseModel) -> Mat3 {
    match *model {
        NoiseModel::Given {
            variance_factor,
            drift_factor,
            extra_trans_std_m,
            ..
        } => {
            let block = |c: Option<Mat6>| -> Mat3 {
                c.map_or_else(Mat3::zeros, |c| c.fixed_view::<3, 3>(0, 0).into())
            };
            block(p.cov_b) * variance_factor
                + block(p.drift_b) * drift_factor
                + Mat3::identity() * extra_trans_std_m.powi(2)
        }
        NoiseModel::Isotropic { trans_std_m, .. } => Mat3::identity() * trans_std_m.powi(2),
    }
}

/// The expected information that b's translation noise alone contributes (rotation block),
/// for pairs weighted by `weights` (kernel weights included).
pub fn noise_information(
    pairs: &[&PairData],
    weights: &[Mat6],
    x: &XData,
    model: &NoiseModel,
) -> Mat6 {
    let hats = [Vec3::x(), Vec3::y(), Vec3::z()].map(|e| so3::hat(&e));
    let mut n = Mat3::zeros();
    for (p, w) in pairs.iter().zip(weights) {
        let w_tt: Mat3 = w.fixed_view::<3, 3>(0, 0).into();
        let m = x.r.transpose() * w_tt * x.r;
        let s = b_translation_noise(p, model);
        for k in 0..3 {
            for l in 0..3 {
                if s[(k, l)] != 0.0 {
                    n += hats[k].transpose() * m * hats[l] * s[(k, l)];
                }
            }
        }
    }
    let mut out = Mat6::zeros();
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&n);
    out
}

/// `h` without what `noise` explains: in the generalised eigenbasis of `(h - noise, h)`, each
/// direction keeps its signal share `mu` of the information, or none when `mu` is below
/// [`NOISE_DOMINATED`].
pub fn without_noise(h: &Mat6, noise: &Mat6) -> Mat6 {
    let hd = DMatrix::from_column_slice(6, 6, h.as_slice());
    let eig = hd.clone().symmetric_eigen();
    let lmax = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(*v));
    let keep: Vec<usize> = (0..6)
        .filter(|&k| eig.eigenvalues[k] > 1e-12 * lmax)
        .collect();
    if keep.is_empty() {
        return *h;
    }
    // U Lambda^(1/2) on the range of h.
    let half = DMatrix::from_fn(6, keep.len(), |r, c| {
        eig.eigenvectors[(r, keep[c])] * eig.eigenvalues[keep[c]].sqrt()
    });
    let inv_half = DMatrix::from_fn(6, keep.len(), |r, c| {
        eig.eigenvectors[(r, keep[c])] / eig.eigenvalues[keep[c]].sqrt()
    });
    let signal = &hd - DMatrix::from_column_slice(6, 6, noise.as_slice());
    let shares = (inv_half.transpose() * signal * &inv_half).symmetric_eigen();
    let mu = DVector::from_iterator(
        keep.len(),
        shares
            .eigenvalues
            .iter()
            .map(|&m| if m < NOISE_DOMINATED { 0.0 } else { m.min(1.0) }),
    );
    let basis = &half * &shares.eigenvectors;
    let out = &basis * DMatrix::from_diagonal(&mu) * basis.transpose();
    Mat6::from_fn(|r, c| 0.5 * (out[(r, c)] + out[(c, r)]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::Vec6;

    #[test]
    fn noise_free_information_is_kept_and_noise_made_directions_are_removed() {
        let h = Mat6::from_diagonal(&Vec6::new(4.0, 5.0, 6.0, 100.0, 200.0, 300.0));
        assert!((without_noise(&h, &Mat6::zeros()) - h).norm() < 1e-9 * h.norm());
        // The rotation about x is 90% noise, about y 10%.
        let mut noise = Mat6::zeros();
        noise[(3, 3)] = 90.0;
        noise[(4, 4)] = 20.0;
        let out = without_noise(&h, &noise);
        assert!(out[(3, 3)].abs() < 1e-9, "{}", out[(3, 3)]);
        assert!((out[(4, 4)] - 180.0).abs() < 1e-6, "{}", out[(4, 4)]);
        assert!((out[(5, 5)] - 300.0).abs() < 1e-6);
    }
}
