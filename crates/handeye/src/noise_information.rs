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
//!
//! The noise enters `J` in other ways too: a robot that circles at a constant rate makes every
//! motion pair the same, and only the noise's scatter of the rotation axes and translations
//! "informs" the rotation about the axis and the lever arm across it. Those terms are not
//! worked out one by one: [`simulated_noise_information`] measures them, as the information's
//! growth when each pair's motions are perturbed once more by the noise model (second order
//! in the noise, so one more dose adds what the first one put in). With fixed seeds it is
//! deterministic.

use crate::mle::normal_equations;
use crate::noise::NoiseModel;
use crate::residual::{PairData, XData};
use lidarcal_core::{se3, so3, Kernel, Mat3, Mat6, Pose, Vec3, Vec6};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Perturbed copies averaged by [`simulated_noise_information`].
pub const NOISE_DRAWS: u64 = 4;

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

/// Each sensor's noise over pair `p` under `model` (jitter and drift), `(a, b)`.
fn motion_noise(p: &PairData, model: &NoiseModel) -> (Mat6, Mat6) {
    let (mut ca, mut cb) = model.motion_jitter(p);
    if let NoiseModel::Given { drift_factor, .. } = *model {
        ca += p.drift_a.unwrap_or_else(Mat6::zeros) * drift_factor;
        cb += p.drift_b.unwrap_or_else(Mat6::zeros) * drift_factor;
    }
    (ca, cb)
}

/// A draw of `N(0, c)` (zero where `c` is not positive definite).
fn draw(rng: &mut ChaCha8Rng, c: &Mat6) -> Vec6 {
    let z = Vec6::from_fn(|_, _| StandardNormal.sample(rng));
    c.cholesky().map_or_else(Vec6::zeros, |l| l.l() * z)
}

/// `m Exp(e)` as a rotation matrix and translation.
fn perturbed(r: &Mat3, t: &Vec3, e: &Vec6, keep_rotation: bool) -> (Mat3, Vec3) {
    let mut e = *e;
    if keep_rotation {
        e.fixed_rows_mut::<3>(3).fill(0.0);
    }
    let m = Pose::from_parts(
        nalgebra::Translation3::from(*t),
        nalgebra::UnitQuaternion::from_matrix(r),
    ) * se3::exp(&e);
    (
        m.rotation.to_rotation_matrix().into_inner(),
        m.translation.vector,
    )
}

/// The information that the noise alone puts into `sum J^T W J` at `x`, measured: the mean
/// growth of the information over [`NOISE_DRAWS`] copies of `pairs` whose motions are perturbed
/// once more by `model` (see the module). A pair whose rotations were set to none (within
/// their noise) keeps them so.
pub fn simulated_noise_information(
    pairs: &[&PairData],
    weights: &[Mat6],
    x: &Pose,
    model: &NoiseModel,
) -> Mat6 {
    let h0 = normal_equations(pairs, weights, x, Kernel::None).0;
    let mut sum = Mat6::zeros();
    for k in 0..NOISE_DRAWS {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0000 + k);
        let copies: Vec<PairData> = pairs
            .iter()
            .map(|p| {
                let still = p.ra == Mat3::identity() && p.rb == Mat3::identity();
                let (ca, cb) = motion_noise(p, model);
                let (ra, ta) = perturbed(&p.ra, &p.ta, &draw(&mut rng, &ca), still);
                let (rb, tb) = perturbed(&p.rb, &p.tb, &draw(&mut rng, &cb), still);
                PairData {
                    ra,
                    ta,
                    rb,
                    tb,
                    ..(*p).clone()
                }
            })
            .collect();
        let refs: Vec<&PairData> = copies.iter().collect();
        sum += normal_equations(&refs, weights, x, Kernel::None).0;
    }
    let grown = sum / NOISE_DRAWS as f64 - h0;
    // Symmetric and positive semi-definite (a draw can shrink a direction by chance).
    let eig = (0.5 * (grown + grown.transpose())).symmetric_eigen();
    let d = eig.eigenvalues.map(|v| v.max(0.0));
    eig.eigenvectors * Mat6::from_diagonal(&d) * eig.eigenvectors.transpose()
}

/// A matrix at least as large as both `a` and `b` (positive semi-definite): `a` plus the
/// positive part of `b - a`.
pub fn larger(a: &Mat6, b: &Mat6) -> Mat6 {
    let eig = (0.5 * ((b - a) + (b - a).transpose())).symmetric_eigen();
    let d = eig.eigenvalues.map(|v| v.max(0.0));
    a + eig.eigenvectors * Mat6::from_diagonal(&d) * eig.eigenvectors.transpose()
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
