//! The keyframes' measurements of the extrinsic combined: a robust information-weighted mean
//! on the tangent space, and its covariance from the keyframes' own scatter.

use lidarcal_core::{se3, Mat6, Pose, Vec6};

/// One keyframe's measurement (the extrinsic, its covariance, right perturbation).
#[derive(Clone, Debug)]
pub(crate) struct Measured {
    pub(crate) a_from_b: Pose,
    pub(crate) covariance: Mat6,
}

/// The combined estimate.
#[derive(Clone, Debug)]
pub(crate) struct Combined {
    pub(crate) a_from_b: Pose,
    pub(crate) covariance: Mat6,
    /// Keyframes down-weighted as outliers (Huber weight below 1/2).
    pub(crate) outliers: usize,
}

/// Median of chi-square with 6 degrees of freedom: a keyframe's squared Mahalanobis residual
/// is that large at the median when its covariance is right up to a common scale.
const CHI2_6_MEDIAN: f64 = 5.348;
/// Huber's threshold on the scale-normalised squared residual (chi-square(6) 95%).
const HUBER_CHI2: f64 = 12.59;

/// Combine the measurements about `start` (the hand-eye estimate).
///
/// The weights are each keyframe's information (its match's clustered covariance inverted),
/// which says which directions a keyframe determines (a tunnel's axis barely); the covariance
/// is the sandwich of the weighted scores' scatter, so it rests on how much the keyframes
/// really disagree, but never below what the matches' covariances give.
pub(crate) fn combine(start: &Pose, measured: &[Measured]) -> Option<Combined> {
    let infos: Vec<(Mat6, &Measured)> = measured
        .iter()
        .filter_map(|m| {
            let w = (m.covariance + m.covariance.transpose()) * 0.5;
            w.try_inverse()
                .filter(|w| w.iter().all(|v| v.is_finite()))
                .map(|w| (w, m))
        })
        .collect();
    let k = infos.len();
    if k < 7 {
        return None;
    }
    let mut centre = *start;
    let mut weights = vec![1.0; k];
    let mut step = Vec6::zeros();
    let mut residuals = vec![Vec6::zeros(); k];
    for _round in 0..3 {
        let xi: Vec<Vec6> = infos
            .iter()
            .map(|(_, m)| se3::log(&(centre.inverse() * m.a_from_b)))
            .collect();
        for _irls in 0..10 {
            let (mut a, mut b) = (Mat6::zeros(), Vec6::zeros());
            for ((w, _), (x, h)) in infos.iter().zip(xi.iter().zip(&weights)) {
                a += w * *h;
                b += w * x * *h;
            }
            step = a.try_inverse()? * b;
            let d2: Vec<f64> = infos
                .iter()
                .zip(&xi)
                .map(|((w, _), x)| {
                    let r = x - step;
                    r.dot(&(w * r))
                })
                .collect();
            let mut sorted = d2.clone();
            sorted.sort_by(f64::total_cmp);
            let scale2 = (sorted[k / 2] / CHI2_6_MEDIAN).max(1e-30);
            weights = d2
                .iter()
                .map(|d| {
                    let z2 = d / scale2;
                    if z2 <= HUBER_CHI2 {
                        1.0
                    } else {
                        (HUBER_CHI2 / z2).sqrt()
                    }
                })
                .collect();
            for (r, x) in residuals.iter_mut().zip(&xi) {
                *r = x - step;
            }
        }
        centre *= se3::exp(&step);
    }
    // The sandwich A^-1 M A^-1 at the estimate. The keyframes are taken as independent: their
    // local maps share few reference scans (see `RefineParams::window_s`), and the dominant
    // error of each is its own scan's match. (Products of neighbouring keyframes' scores as
    // well, a HAC estimate, made the covariance so noisy that the NEES of independent keyframes
    // rose from 6.3 to 11.)
    let mut a = Mat6::zeros();
    let scores: Vec<Vec6> = infos
        .iter()
        .zip(residuals.iter().zip(&weights))
        .map(|((w, _), (r, h))| {
            a += w * *h;
            w * r * *h
        })
        .collect();
    let mut m = Mat6::zeros();
    for g in &scores {
        m += g * g.transpose();
    }
    // Never tighter than the matches' own covariances say (in the whitened coordinates of
    // A, the scatter's ratio to the model raised to at least 1 along every direction): when
    // no keyframe can move the estimate along a direction (a height 25 cm off, beyond the
    // voxels' reach, with floor points that find no voxel), they all stay at the start, their
    // scatter along it is nil, and only the model says how little they know.
    let chol = a.cholesky()?;
    let l_inv = chol.l().try_inverse()?;
    let small_sample = k as f64 / (k as f64 - 6.0);
    let ratio = l_inv * m * l_inv.transpose() * small_sample;
    let eig = ((ratio + ratio.transpose()) * 0.5).symmetric_eigen();
    let floored = eig.eigenvectors
        * Mat6::from_diagonal(&eig.eigenvalues.map(|v| v.max(1.0)))
        * eig.eigenvectors.transpose();
    let mut covariance = l_inv.transpose() * floored * l_inv;
    covariance = (covariance + covariance.transpose()) * 0.5;
    Some(Combined {
        a_from_b: centre,
        covariance,
        outliers: weights.iter().filter(|w| **w < 0.5).count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Keyframes with independent errors of stated covariances scaled by an unknown factor,
    /// some far off: the estimate is near the truth, outliers are caught, and over many trials
    /// the stated covariance matches the spread (NEES near 6).
    #[test]
    fn the_combined_estimate_is_robust_and_its_covariance_honest() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let truth = se3::exp(&Vec6::new(-0.5, 0.32, 0.0, 0.0, 0.0, 1.57));
        let start = truth * se3::exp(&Vec6::new(0.01, -0.01, 0.005, 0.001, 0.0, -0.001));
        let trials = 200;
        let mut nees = 0.0;
        for _ in 0..trials {
            let measured: Vec<Measured> = (0..60)
                .map(|i| {
                    // A tunnel-like keyframe: x barely determined (std 5 cm), the rest 2 mm /
                    // 0.02 deg; the stated covariance a quarter of the true one (the scatter
                    // says more).
                    let std = Vec6::new(0.05, 0.002, 0.002, 3e-4, 3e-4, 3e-4);
                    let mut e = Vec6::from_fn(|r, _| std[r] * unit.sample(&mut rng));
                    if i % 20 == 3 {
                        e[1] += 0.1; // an outlier: 10 cm off
                    }
                    let covariance = Mat6::from_diagonal(&std.map(|s| 0.25 * s * s));
                    Measured {
                        a_from_b: truth * se3::exp(&e),
                        covariance,
                    }
                })
                .collect();
            let c = combine(&start, &measured).expect("enough keyframes");
            let e = se3::log(&(truth.inverse() * c.a_from_b));
            assert!(e[1].abs() < 0.003, "outliers pulled y by {} m", e[1]);
            assert!(c.outliers >= 3);
            nees += e.dot(&(c.covariance.try_inverse().unwrap() * e));
        }
        let mean = nees / trials as f64;
        eprintln!("mean NEES {mean:.2} (6 expected)");
        assert!((4.8..8.4).contains(&mean), "mean NEES {mean}");
    }

    /// Keyframes that all stayed at the start along a direction their matches barely see
    /// (std 1 m stated): the scatter along it is nil, and the covariance keeps the model's.
    #[test]
    fn a_direction_no_keyframe_could_move_keeps_its_uncertainty() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let start = se3::exp(&Vec6::new(-0.5, 0.3, 0.0, 0.0, 0.0, 1.57));
        let measured: Vec<Measured> = (0..40)
            .map(|_| {
                let std = Vec6::new(0.002, 0.002, 0.0, 3e-4, 3e-4, 3e-4);
                let e = Vec6::from_fn(|r, _| std[r] * unit.sample(&mut rng));
                let stated = Vec6::new(4e-6, 4e-6, 1.0, 1e-7, 1e-7, 1e-7);
                Measured {
                    a_from_b: start * se3::exp(&e),
                    covariance: Mat6::from_diagonal(&stated),
                }
            })
            .collect();
        let c = combine(&start, &measured).expect("enough keyframes");
        let z_std = c.covariance[(2, 2)].sqrt();
        assert!(
            z_std > 0.1,
            "z std {z_std}: the keyframes' agreement is not knowledge"
        );
    }
}
