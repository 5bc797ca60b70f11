//! Weak directions of a match: where the scan cannot tell where it is (a tunnel along its
//! axis, a corridor, a floor and one wall), the registration's estimate is noise and its
//! Hessian-based covariance is no guide either (on the simulated tunnel the steps along the
//! axis erred by 4-8 cm where 1.5-2 cm was stated). There the motion prediction is better than
//! the measurement: the step is held to it and reported with the prediction's uncertainty.
//!
//! Weak is measured against the prediction, in its own units. The constant-velocity prediction
//! repeats the last motion, so its covariance `P` is the last motion's plus the change of
//! velocity over one scan (`Q`, from the recent innovations, see [`ChangeModel`]): a filter on
//! the velocity along the weak directions, whose variance grows by `Q` a scan while the scans
//! say nothing there. With `C` the match's stated
//! covariance and `P = L L^T`, the directions in which `L^-1 C L^-T` has an eigenvalue above 1
//! are those where the measurement is less certain than the prediction. Only those are changed: along each, the measurement and the prediction are
//! fused in information form, so the estimate moves towards the prediction and its variance
//! falls to about the prediction's; the other directions keep the measurement untouched, so a
//! well-constrained match is never pulled by the motion model.

use lidarcal_core::{se3, Mat6, Pose, Vec6};

/// Smallest standard deviation of the change of motion per scan, translation [m]: a floor that
/// keeps a smooth stretch from making the prediction overconfident.
const MIN_CHANGE_M: f64 = 0.002;
/// The same for rotation [rad] (0.03 deg).
const MIN_CHANGE_RAD: f64 = 0.03 * std::f64::consts::PI / 180.0;
/// Weight of the newest innovation in the running mean (about the last 20 scans).
const CHANGE_SMOOTHING: f64 = 0.05;

/// How much a scan's motion differs from the last one's: the running mean of the squared
/// innovations (measured motion against the constant-velocity prediction) per axis. Per group
/// (translation, rotation) the median of the three axes is taken for all three: a weak axis's
/// innovations are the measurement's noise, not the motion's change, and at most one axis of a
/// group is weak in a corridor or a round tunnel. The result lies between a floor and the
/// configured cap ([`crate::OdometryParams::prediction_sigma_m`], `prediction_sigma_deg`),
/// which also stands until the first innovations arrive.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChangeModel {
    mean_square: Vec6,
    samples: usize,
}

impl ChangeModel {
    /// Add the innovation of a registered scan (`Log(prediction^-1 * measured)`).
    pub(crate) fn update(&mut self, innovation: &Vec6) {
        if !innovation.iter().all(|v| v.is_finite()) {
            return;
        }
        self.samples += 1;
        // The plain mean over the first scans, then the running mean.
        let w = (1.0 / self.samples as f64).max(CHANGE_SMOOTHING);
        self.mean_square = self.mean_square * (1.0 - w) + innovation.component_mul(innovation) * w;
    }

    /// Covariance of the change of motion over one scan (x y z rx ry rz), each group at most
    /// `cap_m` / `cap_rad` in standard deviation.
    pub(crate) fn covariance(&self, cap_m: f64, cap_rad: f64) -> Mat6 {
        let median = |a: f64, b: f64, c: f64| a.max(b).min(a.min(b).max(c));
        let ms = &self.mean_square;
        let (t, r) = if self.samples == 0 {
            (cap_m * cap_m, cap_rad * cap_rad)
        } else {
            (
                median(ms[0], ms[1], ms[2]).clamp(
                    MIN_CHANGE_M.powi(2),
                    cap_m.powi(2).max(MIN_CHANGE_M.powi(2)),
                ),
                median(ms[3], ms[4], ms[5]).clamp(
                    MIN_CHANGE_RAD.powi(2),
                    cap_rad.powi(2).max(MIN_CHANGE_RAD.powi(2)),
                ),
            )
        };
        Mat6::from_diagonal(&Vec6::new(t, t, t, r, r, r))
    }
}

/// Largest factor by which [`weaken_to_normals`] raises the stated variance along a
/// direction (a std 1,000 times the stated: "unknown", yet finite for what reads it).
const MAX_WEAKENING: f64 = 1e6;

/// The stated covariance of a match, raised along the directions where the information its
/// residuals carry along the surfaces' normals (`normal_information`, see
/// [`lidarcal_registration::target::Clustered`]) is below what the statement claims. In the
/// metric of the statement (`C = L L^T`), the normals' information is `A = L^T N L`; along each
/// eigenvector of `A` with eigenvalue `mu < 1` the variance is raised by `1 / mu` (at most
/// [`MAX_WEAKENING`]). Returns the covariance and the number of directions raised. Along a
/// corridor's axis no normal sees the motion: the statement there came from the points'
/// pull towards their voxels' means, which follows the sampling, not the walls.
pub(crate) fn weaken_to_normals(stated: &Mat6, normal_information: &Mat6) -> Weakened {
    let sym = (stated + stated.transpose()) * 0.5;
    let unchanged = Weakened {
        covariance: *stated,
        raised: 0,
        no_information: Mat6::zeros(),
    };
    if !normal_information.iter().all(|v| v.is_finite()) {
        return unchanged;
    }
    let (normal_information, no_information) = without_degenerate(normal_information);
    let normal_information = &normal_information;
    let Some(chol) = sym.cholesky() else {
        return unchanged;
    };
    let l = chol.l();
    let a = l.transpose() * normal_information * l;
    let eig = ((a + a.transpose()) * 0.5).symmetric_eigen();
    let mut raised = 0;
    let f = eig.eigenvalues.map(|mu| {
        if mu < 1.0 {
            raised += 1;
            (1.0 / mu.max(1.0 / MAX_WEAKENING)).min(MAX_WEAKENING)
        } else {
            1.0
        }
    });
    if raised == 0 {
        return Weakened {
            no_information,
            ..unchanged
        };
    }
    let v = &eig.eigenvectors;
    let inner = v * Mat6::from_diagonal(&f) * v.transpose();
    let out = l * inner * l.transpose();
    Weakened {
        covariance: (out + out.transpose()) * 0.5,
        raised,
        no_information,
    }
}

/// A match's statement after [`weaken_to_normals`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Weakened {
    /// The covariance, raised where the normals say less.
    pub(crate) covariance: Mat6,
    /// Directions raised.
    pub(crate) raised: usize,
    /// Projector (in the tangent, x y z rx ry rz) onto the degenerate directions, where the
    /// normals carry no information at all (zero when there are none). The raised covariance
    /// still states them, at [`MAX_WEAKENING`] times the statement, so that a reader without a
    /// prediction sees "unknown"; a prediction must take them whole (see
    /// [`hold_weak_directions`]): the match's value there is wherever the solver slid to.
    pub(crate) no_information: Mat6,
}

/// A translation (rotation) direction whose normals' information is below this fraction of the
/// best-seen translation's (rotation's) is degenerate: its standard deviation more than 30
/// times the best's. Noise tilts every estimated normal a little, so even a featureless
/// corridor's axis gets some information from them (its std 6-15 mm a step where the walls'
/// own is 0.1 mm, in the test's corridor), but three orders of magnitude less than a real
/// surface gives; on the simulated tunnel the weakest translation's std is at most about 4
/// times the best's.
const DEGENERATE_INFORMATION_RATIO: f64 = 1e-3;

/// `information` with the degenerate translation and rotation directions (see
/// [`DEGENERATE_INFORMATION_RATIO`]) projected out, and the projector onto them.
fn without_degenerate(information: &Mat6) -> (Mat6, Mat6) {
    let mut keep = Mat6::identity();
    for block in [0, 3] {
        let b = information.fixed_view::<3, 3>(block, block).into_owned();
        let eig = ((b + b.transpose()) * 0.5).symmetric_eigen();
        let top = eig.eigenvalues.max();
        if top <= 0.0 {
            continue;
        }
        for (j, &lambda) in eig.eigenvalues.iter().enumerate() {
            if lambda < DEGENERATE_INFORMATION_RATIO * top {
                let mut u = Vec6::zeros();
                u.fixed_rows_mut::<3>(block)
                    .copy_from(&eig.eigenvectors.column(j));
                keep -= u * u.transpose();
            }
        }
    }
    (keep * information * keep, Mat6::identity() - keep)
}

/// The match after its weak directions were held to the prediction.
pub(crate) struct Held {
    pub(crate) pose: Pose,
    pub(crate) covariance: Mat6,
    /// Directions held (0: the match was well constrained in all six).
    pub(crate) directions: usize,
    /// How far the map pins the pose: the share of an error of the prediction that the match
    /// corrects (the held pose is `prediction + G (measured - prediction)` in the tangent).
    /// The identity where nothing is held; towards zero along a held direction.
    pub(crate) pinning: Mat6,
}

/// Variance given to a direction without information when it is held, as a multiple of the
/// prior's total variance: the fusion then takes the prediction there (to 1e-8) with the
/// prediction's variance.
const NO_INFORMATION_FACTOR: f64 = 1e8;

/// Hold the weak directions of the match `measured` (right-perturbation covariance
/// `covariance`) to `predicted`, whose covariance (in the same tangent) is `prior`; `None`
/// (no prediction to hold to) or a prior that is not positive definite leaves the match as
/// it is. Along the directions of `no_information` (a projector, see [`Weakened`]) the match
/// says nothing: they take the prediction whole. (Fused at the stated, raised variance
/// instead, a featureless corridor's axis took a share of wherever the solver slid to at
/// every scan, and the speed along it ran away to 1.4 m a step at a stated 0.3-0.4 m.)
pub(crate) fn hold_weak_directions(
    measured: &Pose,
    covariance: &Mat6,
    predicted: &Pose,
    prior: Option<&Mat6>,
    no_information: &Mat6,
) -> Held {
    let unchanged = Held {
        pose: *measured,
        covariance: *covariance,
        directions: 0,
        pinning: Mat6::identity(),
    };
    let Some(prior) = prior else {
        return unchanged;
    };
    if !covariance
        .iter()
        .chain(prior.iter())
        .chain(no_information.iter())
        .all(|v| v.is_finite())
    {
        return unchanged;
    }
    // Directions without information are fused apart from the rest: the match's value and
    // covariance there are dropped (the solver slid to wherever it stopped), and so are the
    // prior's correlations between them and the rest. Those correlations come from earlier
    // fusions along an estimated null direction a little off the true one (the corridor's
    // axis with a few thousandths of the wall's normal in it: the prior's x-y correlation
    // reached -0.997); kept, the tight wall direction fed them back as information along the
    // axis, and the stated speed there collapsed from 3 m to 0.5 m in two scans while the
    // estimate ran to 1.5 m a step.
    let keep = Mat6::identity() - no_information;
    let (prior, covariance) = if no_information.norm() > 0.0 {
        (
            &(keep * prior * keep + no_information * prior * no_information),
            &(keep * covariance * keep + no_information * (NO_INFORMATION_FACTOR * prior.trace())),
        )
    } else {
        (prior, covariance)
    };
    let Some(chol) = ((prior + prior.transpose()) * 0.5).cholesky() else {
        return unchanged;
    };
    // Whitened by the prior (P = L L^T, w = L^-1 xi): the prior is N(w_p, I), the
    // measurement N(0, M).
    let w_inv = chol.l();
    let Some(w) = w_inv.try_inverse() else {
        return unchanged;
    };
    let m = w * covariance * w.transpose();
    let m = (m + m.transpose()) * 0.5;
    let eig = m.symmetric_eigen();
    if eig.eigenvalues.iter().all(|l| *l <= 1.0) {
        return unchanged;
    }
    let prior = eig.eigenvectors.transpose() * (w * se3::log(&(measured.inverse() * predicted)));
    let mut shift = Vec6::zeros();
    let mut variances = eig.eigenvalues;
    let mut pinned = Vec6::repeat(1.0);
    let mut directions = 0;
    for i in 0..6 {
        let l = eig.eigenvalues[i];
        if l > 1.0 {
            // Measurement 0 with variance l, prior `prior[i]` with variance 1.
            shift[i] = prior[i] * l / (1.0 + l);
            variances[i] = l / (1.0 + l);
            pinned[i] = 1.0 / (1.0 + l);
            directions += 1;
        }
    }
    let v = &eig.eigenvectors;
    let xi = w_inv * (v * shift);
    let c = w_inv * v * Mat6::from_diagonal(&variances) * v.transpose() * w_inv.transpose();
    Held {
        pose: measured * se3::exp(&xi),
        covariance: (c + c.transpose()) * 0.5,
        directions,
        pinning: w_inv * v * Mat6::from_diagonal(&pinned) * v.transpose() * w,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_statement_is_raised_where_the_normals_say_less() {
        let stated = Mat6::identity() * 1e-4;
        // The normals see everything far better than stated: unchanged.
        let strong = Mat6::identity() * 1e5;
        let w = weaken_to_normals(&stated, &strong);
        assert_eq!((w.covariance, w.raised), (stated, 0));
        assert_eq!(w.no_information, Mat6::zeros());
        // Along y they carry a quarter of the stated information: y's variance x4.
        let mut partial = strong;
        partial[(1, 1)] = 0.25e4;
        let Weakened {
            covariance: c,
            raised,
            no_information,
        } = weaken_to_normals(&stated, &partial);
        assert_eq!(raised, 1);
        assert_eq!(no_information, Mat6::zeros());
        assert!((c[(1, 1)] / 4e-4 - 1.0).abs() < 1e-9, "{}", c[(1, 1)]);
        assert!((c[(0, 0)] / 1e-4 - 1.0).abs() < 1e-9);
        // A corridor's axis: its tilted-normal information, 1e-4 of the walls', is degenerate
        // (projected out), so the axis is unknown (the largest raise), the rest untouched.
        let mut corridor = strong;
        corridor[(0, 0)] = 10.0;
        let Weakened {
            covariance: c,
            raised,
            no_information,
        } = weaken_to_normals(&stated, &corridor);
        assert_eq!(raised, 1);
        // ... and it is the one without information.
        let mut x_only = Mat6::zeros();
        x_only[(0, 0)] = 1.0;
        assert!((no_information - x_only).norm() < 1e-12, "{no_information}");
        assert!(
            (c[(0, 0)] / (1e-4 * MAX_WEAKENING) - 1.0).abs() < 1e-6,
            "{}",
            c[(0, 0)]
        );
        assert!((c[(2, 2)] / 1e-4 - 1.0).abs() < 1e-9);
        // A rotation about the axis of a round tunnel alike, in its own block.
        let mut round = strong;
        round[(3, 3)] = 10.0;
        let Weakened {
            covariance: c,
            raised,
            ..
        } = weaken_to_normals(&stated, &round);
        assert_eq!(raised, 1);
        assert!(c[(3, 3)] > 1e-4 * MAX_WEAKENING * 0.99);
        // Not finite: left alone.
        let w = weaken_to_normals(&stated, &(strong * f64::NAN));
        assert_eq!((w.covariance, w.raised), (stated, 0));
    }

    #[test]
    fn the_change_model_takes_each_groups_median_axis_within_its_bounds() {
        let mut m = ChangeModel::default();
        let cap = (0.05, 0.01);
        // Before any innovation: the cap.
        assert!((m.covariance(cap.0, cap.1)[(0, 0)] - 0.0025).abs() < 1e-15);
        // One weak axis (x, 10 cm of noise) does not move the translation's median (5 mm).
        for _ in 0..50 {
            m.update(&Vec6::new(0.1, 0.005, 0.004, 1e-3, 2e-3, 3e-3));
        }
        let q = m.covariance(cap.0, cap.1);
        assert!((q[(0, 0)].sqrt() - 0.005).abs() < 1e-9, "{q}");
        assert!((q[(3, 3)].sqrt() - 2e-3).abs() < 1e-9, "{q}");
        // Tiny innovations: the floors; huge ones: the caps.
        let mut small = ChangeModel::default();
        small.update(&Vec6::zeros());
        assert!((small.covariance(cap.0, cap.1)[(1, 1)].sqrt() - MIN_CHANGE_M).abs() < 1e-12);
        let mut big = ChangeModel::default();
        big.update(&Vec6::repeat(1.0));
        assert!((big.covariance(cap.0, cap.1)[(5, 5)].sqrt() - 0.01).abs() < 1e-12);
    }

    #[test]
    fn a_strong_match_is_untouched_and_a_weak_axis_goes_to_the_prediction() {
        let measured = Pose::identity();
        let predicted = se3::exp(&Vec6::new(0.05, 0.002, 0.0, 0.0, 0.0, 0.001));
        let sigma = Vec6::new(0.01, 0.01, 0.01, 0.004, 0.004, 0.004);
        let prior = Mat6::from_diagonal(&sigma.component_mul(&sigma));
        let sigma = Some(&prior);
        // Every direction better than the prior: nothing changes.
        let strong = Mat6::identity() * 1e-6;
        let h = hold_weak_directions(&measured, &strong, &predicted, sigma, &Mat6::zeros());
        assert_eq!(h.directions, 0);
        assert_eq!(h.pose, measured);
        assert_eq!(h.covariance, strong);
        assert_eq!(h.pinning, Mat6::identity());
        // x at 10 cm std (weak), the rest at 1 mm / 1 mrad.
        let mut weak = Mat6::identity() * 1e-6;
        weak[(0, 0)] = 0.01;
        let h = hold_weak_directions(&measured, &weak, &predicted, sigma, &Mat6::zeros());
        assert_eq!(h.directions, 1);
        let xi = se3::log(&h.pose);
        // x fused: 0.05 * 100 / 101; the others untouched.
        assert!((xi[0] - 0.05 * 100.0 / 101.0).abs() < 1e-9, "{xi}");
        assert!(xi.rows(1, 5).norm() < 1e-12, "{xi}");
        assert!((h.covariance[(0, 0)] - 1e-4 * 100.0 / 101.0).abs() < 1e-12);
        assert!((h.covariance[(1, 1)] - 1e-6).abs() < 1e-15);
        // The map pins x by 1 / 101 of a prediction error there, the rest fully.
        let mut g = Mat6::identity();
        g[(0, 0)] = 1.0 / 101.0;
        assert!((h.pinning - g).norm() < 1e-9, "{}", h.pinning);
        // The same x without information: the prediction whole, at its variance.
        let mut none = Mat6::zeros();
        none[(0, 0)] = 1.0;
        let h = hold_weak_directions(&measured, &weak, &predicted, sigma, &none);
        assert_eq!(h.directions, 1);
        let xi = se3::log(&h.pose);
        assert!((xi[0] - 0.05).abs() < 1e-8, "{xi}");
        assert!((h.covariance[(0, 0)] / 1e-4 - 1.0).abs() < 1e-6);
        assert!((h.covariance[(1, 1)] - 1e-6).abs() < 1e-15);
        assert!(h.pinning[(0, 0)].abs() < 1e-6, "{}", h.pinning);
        // Without a prediction it changes nothing.
        let h = hold_weak_directions(&measured, &weak, &predicted, None, &none);
        assert_eq!((h.pose, h.covariance, h.directions), (measured, weak, 0));
    }
}
