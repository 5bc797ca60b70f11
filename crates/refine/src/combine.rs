//! The keyframes' measurements of the extrinsic combined: a robust information-weighted fit
//! on the tangent space of the extrinsic and the clock offset, and its covariance from the
//! keyframes' own scatter.
//!
//! The clock offset: keyframe `k` placed the reference at `t - d` on its clock. Were the
//! offset `d + delta`, its measurement would be `X Exp(-delta Ad(X^-1) v_k)` with `X` the
//! extrinsic and `v_k` the reference's body velocity there (right perturbation:
//! `A(t - d - delta) = A(t - d) Exp(-delta v_k)`). A constant error of the offset is then a
//! keyframe-to-keyframe pattern that follows the velocity, which an error of the extrinsic
//! (the same for all) is not: where the velocity varies (turning one way, then the other)
//! the keyframes determine the offset; at constant velocity it mixes with the extrinsic and
//! the fit leaves it where it was (a weak prior), with its variance to say so.

use lidarcal_core::{se3, Mat6, Pose, Vec6};
use nalgebra::SMatrix;

pub use lidarcal_core::{Mat7, Vec7};

/// One keyframe's measurement (the extrinsic, its covariance, right perturbation), and the
/// reference's body velocity where it was placed.
#[derive(Clone, Debug)]
pub(crate) struct Measured {
    pub(crate) a_from_b: Pose,
    pub(crate) covariance: Mat6,
    pub(crate) velocity: Vec6,
    /// The instant it was placed at, on the reference's clock [s].
    pub(crate) t_s: f64,
    /// Its group: keyframes of one group share the reference's scans, and their scores are
    /// summed before their scatter is taken (a cluster-robust sandwich).
    pub(crate) group: usize,
}

/// The combined estimate.
#[derive(Clone, Debug)]
pub(crate) struct Combined {
    pub(crate) a_from_b: Pose,
    /// The clock offset's correction [s] (to add to the offset the keyframes were placed with).
    pub(crate) offset_correction_s: f64,
    /// Covariance of the extrinsic (right perturbation) and the offset.
    pub(crate) covariance: Mat7,
    /// Keyframes down-weighted as outliers (Huber weight below 1/2).
    pub(crate) outliers: usize,
}

/// Median of chi-square with 6 degrees of freedom: a keyframe's squared Mahalanobis residual
/// is that large at the median when its covariance is right up to a common scale.
const CHI2_6_MEDIAN: f64 = 5.348;
/// Huber's threshold on the scale-normalised squared residual (chi-square(6) 95%).
const HUBER_CHI2: f64 = 12.59;
/// The offset's prior information [1/s^2] (a std of 10 s: nothing, but a fit that the
/// keyframes cannot move along the offset stays solvable and keeps it where it was).
const OFFSET_PRIOR_INFORMATION: f64 = 0.01;

/// How a measurement about `centre` moves per second of offset, the reference's body
/// velocity there `velocity`.
pub(crate) fn offset_column(centre: &Pose, velocity: &Vec6) -> Vec6 {
    -(se3::adjoint(&centre.inverse()) * velocity)
}

/// `[I | J]`: how keyframe `m`'s measurement about `centre` moves with the extrinsic's right
/// perturbation and the offset.
fn design(centre: &Pose, m: &Measured) -> SMatrix<f64, 6, 7> {
    let j = offset_column(centre, &m.velocity);
    let mut h = SMatrix::<f64, 6, 7>::zeros();
    h.fixed_view_mut::<6, 6>(0, 0).copy_from(&Mat6::identity());
    h.fixed_view_mut::<6, 1>(0, 6).copy_from(&j);
    h
}

/// Combine the measurements about `start` (the hand-eye estimate, its offset unchanged).
/// `drift`: the reference time of the clock the keyframes were placed with and the variance of
/// its rate (see below), when that rate is uncertain.
///
/// The weights are each keyframe's information (its match's clustered covariance inverted),
/// which says which directions a keyframe determines (a tunnel's axis barely); the covariance
/// is the sandwich of the weighted scores' scatter, so it rests on how much the keyframes
/// really disagree, but never below what the matches' covariances give.
/// An uncertain clock parameter beyond the offset, with its variance: a keyframe at time `t`
/// (the reference's clock) is misplaced in offset by its error times the parameter's lever.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Nuisance {
    /// The rate about `t_ref_s` (lever `t - t_ref_s`) [(s/s)^2].
    Rate { t_ref_s: f64, variance: f64 },
    /// A jump at `at_s` (lever -1 before it, 0 after) [s^2].
    Jump { at_s: f64, variance: f64 },
}

impl Nuisance {
    fn lever(&self, t: f64) -> f64 {
        match *self {
            Nuisance::Rate { t_ref_s, .. } => t - t_ref_s,
            Nuisance::Jump { at_s, .. } if t < at_s => -1.0,
            Nuisance::Jump { .. } => 0.0,
        }
    }

    fn variance(&self) -> f64 {
        match *self {
            Nuisance::Rate { variance, .. } | Nuisance::Jump { variance, .. } => variance,
        }
    }
}

pub(crate) fn combine(
    start: &Pose,
    measured: &[Measured],
    nuisances: &[Nuisance],
) -> Option<Combined> {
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
    if k < 8 {
        return None;
    }
    let prior = {
        let mut p = Mat7::zeros();
        p[(6, 6)] = OFFSET_PRIOR_INFORMATION;
        p
    };
    let mut centre = *start;
    let mut offset = 0.0;
    let mut weights = vec![1.0; k];
    let mut residuals = vec![Vec6::zeros(); k];
    let mut designs = Vec::new();
    for _round in 0..3 {
        designs = infos.iter().map(|(_, m)| design(&centre, m)).collect();
        let xi: Vec<Vec6> = infos
            .iter()
            .zip(&designs)
            .map(|((_, m), h)| {
                se3::log(&(centre.inverse() * m.a_from_b)) - h.fixed_view::<6, 1>(0, 6) * offset
            })
            .collect();
        let mut step = Vec7::zeros();
        for _irls in 0..10 {
            let (mut a, mut b) = (prior, Vec7::zeros());
            for (((w, _), h), (x, wt)) in infos.iter().zip(&designs).zip(xi.iter().zip(&weights)) {
                let hw = h.transpose() * w * *wt;
                a += hw * h;
                b += hw * x;
            }
            b[6] -= OFFSET_PRIOR_INFORMATION * offset;
            step = a.try_inverse()? * b;
            for (r, (x, h)) in residuals.iter_mut().zip(xi.iter().zip(&designs)) {
                *r = x - h * step;
            }
            let d2: Vec<f64> = infos
                .iter()
                .zip(&residuals)
                .map(|((w, _), r)| r.dot(&(w * r)))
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
        }
        centre *= se3::exp(&step.fixed_rows::<6>(0).into_owned());
        offset += step[6];
    }
    // The sandwich A^-1 M A^-1 at the estimate. Keyframes of different groups are taken as
    // independent: at the default spacing their local maps share few reference scans (see
    // `RefineParams::window_s`), and the dominant error of each is its own scan's match.
    // Keyframes of one group (a short recording's, denser than that) share their maps: their
    // scores are summed first. (Products of neighbouring keyframes' scores as well, a HAC
    // estimate, made the covariance so noisy that the NEES of independent keyframes rose from
    // 6.3 to 11.)
    let mut a = prior;
    let mut scores: Vec<(usize, Vec7)> = Vec::new();
    for (((w, measured), h), (r, wt)) in infos
        .iter()
        .zip(&designs)
        .zip(residuals.iter().zip(&weights))
    {
        let hw = h.transpose() * w * *wt;
        a += hw * h;
        let g = hw * r;
        match scores.last_mut() {
            Some((group, sum)) if *group == measured.group => *sum += g,
            _ => scores.push((measured.group, g)),
        }
    }
    let m: Mat7 = scores.iter().map(|(_, g)| g * g.transpose()).sum();
    let groups = scores.len();
    // Never tighter than the matches' own covariances say (in the whitened coordinates of
    // A, the scatter's ratio to the model raised to at least 1 along every direction): when
    // no keyframe can move the estimate along a direction (a height 25 cm off, beyond the
    // voxels' reach, with floor points that find no voxel), they all stay at the start, their
    // scatter along it is nil, and only the model says how little they know.
    let chol = a.cholesky()?;
    let l_inv = chol.l().try_inverse()?;
    // CR1's correction for G groups of k keyframes and 7 unknowns: k / (k - 7) when every
    // keyframe is its own group.
    let small_sample = if groups > 1 {
        groups as f64 / (groups as f64 - 1.0) * (k as f64 - 1.0) / (k as f64 - 7.0)
    } else {
        f64::INFINITY
    };
    let ratio = l_inv * m * l_inv.transpose() * small_sample;
    let eig = ((ratio + ratio.transpose()) * 0.5).symmetric_eigen();
    let floored = if groups < k {
        // Few groups (a short recording's): the scatter of a dozen scores in seven dimensions
        // is too noisy to invert (mean NEES 15 of 6 on twelve groups); the matches' shape is
        // kept and only its scale taken from the scatter, over the directions it has.
        let top = eig.eigenvalues.max().max(0.0);
        let live: Vec<f64> = eig
            .eigenvalues
            .iter()
            .copied()
            .filter(|v| *v > 1e-9 * top)
            .collect();
        let scale = live.iter().sum::<f64>() / live.len().max(1) as f64;
        Mat7::identity() * scale.max(1.0)
    } else {
        eig.eigenvectors
            * Mat7::from_diagonal(&eig.eigenvalues.map(|v| v.max(1.0)))
            * eig.eigenvectors.transpose()
    };
    let mut covariance = l_inv.transpose() * floored * l_inv;
    // A rate error `e` of the clock misplaces keyframe k by `e (t_k - t_ref)` in offset: its
    // measurement moves by the offset's column times that, and the estimate by
    // `s e = A^-1 sum_k H_k' W_k (j_k (t_k - t_ref)) e`. The keyframes' offsets are then not
    // the offset at `t_ref` but at the time their information leans to (where the velocity
    // varied most); the rate's variance carried through `s` says how uncertain that makes
    // the offset, and the extrinsic with it. (Measured, a clock 120 ppm off that the motion
    // found alike at 63 ppm: the map's offset had been 2.9 stds off at a stated 0.51 ms.)
    // A jump's error misplaces the keyframes before it alike, by the error itself.
    for n in nuisances {
        let mut g = Vec7::zeros();
        for (((w, m), h), wt) in infos.iter().zip(&designs).zip(&weights) {
            let moved = h.column(6) * n.lever(m.t_s);
            g += h.transpose() * (w * moved) * *wt;
        }
        let sensitivity = chol.solve(&g);
        covariance += sensitivity * sensitivity.transpose() * n.variance();
    }
    covariance = (covariance + covariance.transpose()) * 0.5;
    Some(Combined {
        a_from_b: centre,
        offset_correction_s: offset,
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
                        velocity: Vec6::zeros(),
                        t_s: 0.0,
                        group: i,
                    }
                })
                .collect();
            let c = combine(&start, &measured, &[]).expect("enough keyframes");
            let e = se3::log(&(truth.inverse() * c.a_from_b));
            assert!(e[1].abs() < 0.003, "outliers pulled y by {} m", e[1]);
            assert!(c.outliers >= 3);
            let c6: Mat6 = c.covariance.fixed_view::<6, 6>(0, 0).into_owned();
            nees += e.dot(&(c6.try_inverse().unwrap() * e));
            assert_eq!(c.offset_correction_s, 0.0, "no velocity: the offset stays");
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
            .map(|i| {
                let std = Vec6::new(0.002, 0.002, 0.0, 3e-4, 3e-4, 3e-4);
                let e = Vec6::from_fn(|r, _| std[r] * unit.sample(&mut rng));
                let stated = Vec6::new(4e-6, 4e-6, 1.0, 1e-7, 1e-7, 1e-7);
                Measured {
                    a_from_b: start * se3::exp(&e),
                    covariance: Mat6::from_diagonal(&stated),
                    velocity: Vec6::zeros(),
                    t_s: 0.0,
                    group: i,
                }
            })
            .collect();
        let c = combine(&start, &measured, &[]).expect("enough keyframes");
        let z_std = c.covariance[(2, 2)].sqrt();
        assert!(
            z_std > 0.1,
            "z std {z_std}: the keyframes' agreement is not knowledge"
        );
    }

    /// Keyframes placed with an offset 3 ms off, on a reference that turns one way and then the
    /// other at up to 0.5 rad/s and moves at 1 m/s: the fit finds the offset, and over many
    /// trials the 7-D NEES of the extrinsic and the offset is near 7; the same keyframes at
    /// constant velocity leave the offset where it was, with a std that says so.
    #[test]
    fn the_offset_follows_the_velocity_and_is_left_where_the_velocity_does_not_vary() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let truth = se3::exp(&Vec6::new(-0.5, 0.32, 0.1, 0.02, -0.01, 1.57));
        let delta = 0.003;
        let std = Vec6::new(0.003, 0.002, 0.002, 1e-4, 1e-4, 1e-4);
        let keyframes = |rng: &mut ChaCha8Rng, turning: bool| -> Vec<Measured> {
            (0..50)
                .map(|i| {
                    let t = i as f64 * 0.4;
                    let velocity = if turning {
                        Vec6::new(
                            1.0,
                            0.0,
                            0.0,
                            0.1 * (1.3 * t).cos(),
                            0.0,
                            0.5 * (0.7 * t).sin(),
                        )
                    } else {
                        Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.1)
                    };
                    // Placed at t - d where the truth is t - d - delta.
                    let placed = se3::exp(&(-velocity * delta)) * truth;
                    let e = Vec6::from_fn(|r, _| std[r] * unit.sample(rng));
                    Measured {
                        a_from_b: placed * se3::exp(&e),
                        covariance: Mat6::from_diagonal(&std.map(|s| s * s)),
                        velocity,
                        t_s: 0.0,
                        group: i,
                    }
                })
                .collect()
        };
        let trials = 200;
        let mut nees = 0.0;
        for _ in 0..trials {
            let c = combine(&truth, &keyframes(&mut rng, true), &[]).expect("enough keyframes");
            let e = se3::log(&(truth.inverse() * c.a_from_b));
            let d = c.offset_correction_s - delta;
            let x = Vec7::from_fn(|r, _| if r < 6 { e[r] } else { d });
            nees += x.dot(&(c.covariance.try_inverse().unwrap() * x));
            assert!(d.abs() < 0.001, "offset {} s off", d);
        }
        let mean = nees / trials as f64;
        eprintln!("mean 7-D NEES {mean:.2} (7 expected)");
        assert!((5.6..9.8).contains(&mean), "mean NEES {mean}");
        let c = combine(&truth, &keyframes(&mut rng, false), &[]).expect("enough keyframes");
        let offset_std = c.covariance[(6, 6)].sqrt();
        let z = (c.offset_correction_s - delta) / offset_std;
        assert!(
            offset_std > 0.003 && z.abs() < 3.0,
            "std {offset_std} s, z {z}"
        );
    }
    /// The mean 7-D NEES of the combined estimate over `trials`, with the clock parameter
    /// `nuisance` carried and without, its error drawn at its variance and the keyframes
    /// misplaced in offset by the error times its lever; the velocity varies most early in
    /// the recording (before 20 s), so the keyframes' offset is the one early on.
    fn nees_with_and_without(nuisance: Nuisance, seed: u64) -> (f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let truth = se3::exp(&Vec6::new(-0.5, 0.32, 0.1, 0.02, -0.01, 1.57));
        let std = Vec6::new(0.003, 0.002, 0.002, 1e-4, 1e-4, 1e-4);
        let trials = 200;
        let (mut with, mut without) = (0.0, 0.0);
        for _ in 0..trials {
            let error = nuisance.variance().sqrt() * unit.sample(&mut rng);
            let measured: Vec<Measured> = (0..50)
                .map(|i| {
                    let t = i as f64 * 1.2;
                    let turn = if t < 20.0 { 1.0 } else { 0.1 };
                    let velocity = Vec6::new(
                        1.0,
                        0.0,
                        0.0,
                        0.2 * turn * (1.3 * t).cos(),
                        0.0,
                        0.5 * turn * (0.7 * t).sin(),
                    );
                    let delta = error * nuisance.lever(t);
                    let placed = se3::exp(&(-velocity * delta)) * truth;
                    let e = Vec6::from_fn(|r, _| std[r] * unit.sample(&mut rng));
                    Measured {
                        a_from_b: placed * se3::exp(&e),
                        covariance: Mat6::from_diagonal(&std.map(|s| s * s)),
                        velocity,
                        t_s: t,
                        group: i,
                    }
                })
                .collect();
            for (carried, sum) in [(&[nuisance][..], &mut with), (&[][..], &mut without)] {
                let c = combine(&truth, &measured, carried).expect("enough keyframes");
                let e = se3::log(&(truth.inverse() * c.a_from_b));
                let x = Vec7::from_fn(|r, _| if r < 6 { e[r] } else { c.offset_correction_s });
                *sum += x.dot(&(c.covariance.try_inverse().unwrap() * x)) / trials as f64;
            }
        }
        (with, without)
    }

    /// Keyframes placed with a clock whose rate is off by a random error of known variance:
    /// only the covariance that carries the rate's variance holds the truth (7-D NEES near 7;
    /// without it, far above). Measured 5.4 against 113: a little conservative, since the
    /// keyframes' scatter, which the sandwich holds, already shows part of the misplacement.
    #[test]
    fn an_uncertain_clock_rate_is_carried_into_the_covariance() {
        let rate = Nuisance::Rate {
            t_ref_s: 30.0,
            variance: 100e-6 * 100e-6,
        };
        let (with, without) = nees_with_and_without(rate, 5);
        eprintln!("mean 7-D NEES {with:.2} with the rate's variance, {without:.2} without");
        assert!((4.5..9.8).contains(&with), "mean NEES {with}");
        assert!(
            without > 2.0 * with,
            "without the rate's variance: {without}"
        );
    }

    /// Keyframes before a clock jump placed with a jump off by a random error of 2 ms std
    /// (those after it are right): the covariance that carries the jump's variance holds the
    /// truth, without it the offset is overconfident.
    #[test]
    fn an_uncertain_clock_jump_is_carried_into_the_covariance() {
        let jump = Nuisance::Jump {
            at_s: 25.0,
            variance: 0.002 * 0.002,
        };
        let (with, without) = nees_with_and_without(jump, 6);
        eprintln!("mean 7-D NEES {with:.2} with the jump's variance, {without:.2} without");
        assert!((4.5..9.8).contains(&with), "mean NEES {with}");
        assert!(
            without > 2.0 * with,
            "without the jump's variance: {without}"
        );
    }

    /// Keyframes in groups of five that share their group's error (a short recording's dense
    /// keyframes on one local map): summed by group, the scatter states what the groups'
    /// errors do (mean NEES near 6); taken one by one, it would state five times too little.
    #[test]
    fn keyframes_sharing_a_map_are_counted_by_group() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let truth = se3::exp(&Vec6::new(0.3, 0.0, -0.45, 0.0, 0.15, 0.0));
        let std = Vec6::new(0.002, 0.002, 0.002, 2e-4, 2e-4, 2e-4);
        let trials = 200;
        let (mut grouped, mut single) = (0.0, 0.0);
        for _ in 0..trials {
            let mut shared = Vec6::zeros();
            let mut measured = Vec::new();
            for i in 0..60 {
                if i % 5 == 0 {
                    shared = Vec6::from_fn(|r, _| std[r] * unit.sample(&mut rng));
                }
                let own = Vec6::from_fn(|r, _| 0.2 * std[r] * unit.sample(&mut rng));
                measured.push(Measured {
                    a_from_b: truth * se3::exp(&(shared + own)),
                    covariance: Mat6::from_diagonal(&std.map(|s| 0.04 * s * s)),
                    velocity: Vec6::zeros(),
                    t_s: i as f64 * 0.2,
                    group: i / 5,
                });
            }
            let nees = |measured: &[Measured]| {
                let c = combine(&truth, measured, &[]).expect("enough keyframes");
                let e = se3::log(&(truth.inverse() * c.a_from_b));
                let c6: Mat6 = c.covariance.fixed_view::<6, 6>(0, 0).into_owned();
                e.dot(&(c6.try_inverse().unwrap() * e))
            };
            grouped += nees(&measured);
            for (i, m) in measured.iter_mut().enumerate() {
                m.group = i;
            }
            single += nees(&measured);
        }
        let (grouped, single) = (grouped / trials as f64, single / trials as f64);
        eprintln!("mean NEES grouped {grouped:.2}, one by one {single:.2} (6 expected)");
        assert!((4.5..9.0).contains(&grouped), "grouped {grouped}");
        assert!(single > 15.0, "one by one {single}");
    }
}
