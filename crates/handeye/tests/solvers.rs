//! Every solver on noise-free data (exact recovery), and the maximum-likelihood solver on noisy
//! synthetic data against the Cramer-Rao bound, with degenerate and bad input.

use lidarcal_core::{se3, FramePair, Mat6, MotionPair, Pose};
use lidarcal_handeye::bound::{fisher_information, rmse_bounds};
use lidarcal_handeye::closed_form::{ClosedForm, ClosedFormError};
use lidarcal_handeye::mle::full_basis;
use lidarcal_handeye::residual::PairData;
use lidarcal_handeye::{
    calibrate, HandEyeError, HandEyeParams, Method, Prior, UNOBSERVABLE_VARIANCE,
};
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};

fn error(est: &Pose, truth: &Pose) -> (f64, f64) {
    let e = se3::log(&(truth.inverse() * est));
    (
        e.fixed_rows::<3>(3).norm(),
        (est.translation.vector - truth.translation.vector).norm(),
    )
}

fn noise_free(profile: MotionProfile) -> (Vec<MotionPair>, Pose) {
    let traj = smooth_trajectory(profile, 120, 5.0, 0.0);
    let params = CaseParams {
        rot_std_rad: 0.0,
        trans_std_m: 0.0,
        ..Default::default()
    };
    (make_case(&traj, &params).pairs, params.a_from_b)
}

fn without_covariance(pairs: &[MotionPair]) -> Vec<MotionPair> {
    pairs
        .iter()
        .map(|p| MotionPair {
            a_covariance: None,
            b_covariance: None,
            a_drift_covariance: None,
            b_drift_covariance: None,
            b_rate: None,
            b_rate_noise_gain: None,
            ..p.clone()
        })
        .collect()
}

#[test]
fn every_solver_recovers_noise_free_extrinsic_exactly() {
    let (pairs, truth) = noise_free(MotionProfile::Smooth6Dof);
    for name in Method::NAMES {
        for cov in [true, false] {
            let input = if cov {
                pairs.clone()
            } else {
                without_covariance(&pairs)
            };
            let params = HandEyeParams {
                method: Method::from_name(name).unwrap(),
                ..Default::default()
            };
            let sol = calibrate(&input, &FramePair::default(), None, &params)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let (er, et) = error(&sol.a_from_b, &truth);
            assert!(
                er < 1e-9 && et < 1e-9,
                "{name} (cov {cov}): {er:e} rad, {et:e} m"
            );
            assert!(
                sol.observability.unobservable.is_empty(),
                "{name}: {:?}",
                sol.observability.unobservable
            );
        }
    }
}

#[test]
fn closed_forms_on_three_pairs() {
    let (pairs, truth) = noise_free(MotionProfile::Smooth6Dof);
    let data: Vec<PairData> = [3, 40, 77]
        .iter()
        .map(|&k| PairData::new(&pairs[k]))
        .collect();
    let refs: Vec<&PairData> = data.iter().collect();
    for c in ClosedForm::ALL {
        let est = c.solve(&refs).unwrap();
        let (er, et) = error(&est, &truth);
        assert!(er < 1e-9 && et < 1e-9, "{}: {er:e} {et:e}", c.name());
    }
}

#[test]
fn closed_forms_report_parallel_axes_instead_of_a_number() {
    let (pairs, _) = noise_free(MotionProfile::Planar);
    let data: Vec<PairData> = pairs.iter().map(PairData::new).collect();
    let refs: Vec<&PairData> = data.iter().collect();
    // Every method, not one: all rotation axes are parallel (planar motion), so the
    // translation along them is undetermined and each must say so rather than give a number.
    for c in ClosedForm::ALL {
        match c.solve(&refs) {
            Err(ClosedFormError::Degenerate(what)) => {
                assert!(
                    !what.is_empty(),
                    "{}: names what is not determined",
                    c.name()
                )
            }
            Ok(p) => panic!(
                "{} gave a number on planar motion: {:?}",
                c.name(),
                p.translation.vector
            ),
        }
    }
}

fn trials(n: u64, case: impl Fn(u64) -> CaseParams, strip: bool) -> (f64, f64) {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 200, 5.0, 0.0);
    let (mut sr, mut st, mut br, mut bt) = (0.0, 0.0, 0.0, 0.0);
    for seed in 0..n {
        let p = case(seed);
        let c = make_case(&traj, &p);
        let input = if strip {
            without_covariance(&c.pairs)
        } else {
            c.pairs.clone()
        };
        let sol = calibrate(
            &input,
            &FramePair::default(),
            None,
            &HandEyeParams::default(),
        )
        .unwrap();
        let (er, et) = error(&sol.a_from_b, &p.a_from_b);
        sr += er * er;
        st += et * et;
        let clean: Vec<PairData> = c
            .true_pairs
            .iter()
            .enumerate()
            .filter(|(k, _)| !c.corrupted.contains(k))
            .map(|(_, q)| PairData::new(q))
            .collect();
        let (r, t) = rmse_bounds(
            &fisher_information(&clean, &p.a_from_b, &Mat6::zeros(), &Mat6::zeros()),
            &full_basis(),
        )
        .unwrap();
        br += r * r;
        bt += t * t;
    }
    ((sr / br).sqrt(), (st / bt).sqrt())
}

#[test]
fn mle_reaches_the_bound_on_smooth_motion() {
    for strip in [false, true] {
        let (r, t) = trials(
            30,
            |seed| CaseParams {
                seed,
                ..Default::default()
            },
            strip,
        );
        eprintln!("strip_cov={strip}: {r:.3}x / {t:.3}x of the bound");
        assert!(r < 1.2 && t < 1.2, "{r} {t}");
    }
}

#[test]
fn mle_ignores_twenty_percent_corrupted_motions() {
    let (r, t) = trials(
        20,
        |seed| CaseParams {
            seed,
            outlier_fraction: 0.2,
            ..Default::default()
        },
        false,
    );
    eprintln!("20% outliers: {r:.3}x / {t:.3}x of the clean bound");
    assert!(r < 1.5 && t < 1.5, "{r} {t}");
}

#[test]
fn planar_motion_marks_translation_along_the_axis_and_holds_it() {
    let traj = smooth_trajectory(MotionProfile::Planar, 200, 5.0, 0.0);
    let params = CaseParams::default();
    let c = make_case(&traj, &params);
    let sol = calibrate(
        &c.pairs,
        &FramePair::default(),
        None,
        &HandEyeParams::default(),
    )
    .unwrap();
    let labels: Vec<&str> = sol
        .observability
        .unobservable
        .iter()
        .map(|d| d.label.as_str())
        .collect();
    assert_eq!(labels, ["translation along z of lidar_a"], "{labels:?}");
    assert!(sol.observability.unobservable[0].reason.contains("planar"));
    // Without a prior the undetermined translation is held at zero, not at noise.
    assert!(
        sol.a_from_b.translation.vector.z.abs() < 5e-3,
        "{}",
        sol.a_from_b.translation.vector.z
    );
    // With a prior it is held at the prior's value, and the rest is still estimated.
    let prior_pose = Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.15),
        params.a_from_b.rotation,
    );
    let prior = Prior {
        a_from_b: prior_pose,
        covariance: None,
    };
    let sol = calibrate(
        &c.pairs,
        &FramePair::default(),
        Some(&prior),
        &HandEyeParams::default(),
    )
    .unwrap();
    let (er, et) = error(&sol.a_from_b, &params.a_from_b);
    assert!(er < 0.5f64.to_radians() && et < 0.02, "{er} {et}");
    // The held direction carries the "unknown" variance (the prior gave no covariance), and
    // the translation along the axis is the prior's.
    let u = sol.observability.unobservable[0].direction;
    let held_variance = (sol.covariance * u).dot(&u);
    assert!(
        (held_variance - UNOBSERVABLE_VARIANCE).abs() < 1e-6 * UNOBSERVABLE_VARIANCE,
        "{held_variance}"
    );
    let axis = sol.a_from_b.rotation * u.fixed_rows::<3>(0).into_owned();
    let along = axis.dot(&sol.a_from_b.translation.vector);
    assert!((along.abs() - 0.15).abs() < 1e-3, "held at {along} m");
    // The determined directions are not marked unknown.
    assert!(sol.observable_covariance.diagonal().max() < 1e-2);
}

#[test]
fn pure_translation_is_an_error_that_says_why() {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 50, 5.0, 0.0);
    let mut c = make_case(
        &traj,
        &CaseParams {
            rot_std_rad: 0.0,
            ..Default::default()
        },
    );
    for p in &mut c.pairs {
        p.a_motion.rotation = nalgebra::UnitQuaternion::identity();
        p.b_motion.rotation = nalgebra::UnitQuaternion::identity();
    }
    let err = calibrate(
        &c.pairs,
        &FramePair::default(),
        None,
        &HandEyeParams::default(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            HandEyeError::TooFewInformativePairs { informative: 0, .. }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("without rotation"));
}

#[test]
fn too_few_pairs_and_non_finite_pairs_are_errors_not_panics() {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 3, 5.0, 0.0);
    let case = make_case(&traj, &CaseParams::default());
    match calibrate(
        &case.pairs,
        &FramePair::default(),
        None,
        &HandEyeParams::default(),
    ) {
        Err(HandEyeError::TooFewInformativePairs { informative, .. }) => assert_eq!(informative, 2),
        other => panic!("{other:?}"),
    }
    assert!(calibrate(&[], &FramePair::default(), None, &HandEyeParams::default()).is_err());
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 60, 5.0, 0.0);
    let mut case = make_case(&traj, &CaseParams::default());
    case.pairs[5].a_motion.translation.vector.x = f64::NAN;
    case.pairs[6].b_covariance = Some(Mat6::from_element(f64::NAN));
    let sol = calibrate(
        &case.pairs,
        &FramePair::default(),
        None,
        &HandEyeParams::default(),
    )
    .unwrap();
    assert_eq!(
        sol.counts.used + sol.counts.uninformative + sol.counts.rejected_as_outliers,
        59
    );
}

#[test]
fn covariance_test_rejects_uncertain_motions() {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 60, 5.0, 0.0);
    let mut case = make_case(&traj, &CaseParams::default());
    for p in case.pairs.iter_mut().take(10) {
        p.a_covariance = Some(Mat6::identity() * 1.0);
    }
    let sol = calibrate(
        &case.pairs,
        &FramePair::default(),
        None,
        &HandEyeParams::default(),
    )
    .unwrap();
    assert_eq!(sol.counts.rejected_by_covariance, 10);
}

/// A straight line at constant heading (a car on a straight road, a cart in a corridor):
/// rotations at the noise level carry no information about the extrinsic's rotation, so the
/// rotation about the direction of travel must be flagged, not estimated. Before, it came out
/// as `roll -52 deg ± 1.1` (truth 5) and, on other noise seeds, -100, -151, -76, each "± 1.1".
#[test]
fn driving_straight_leaves_the_rotation_about_the_travel_direction_undetermined() {
    use lidarcal_core::trajectory::StampedPose;
    use lidarcal_core::{so3, Trajectory, Vec3};
    let straight = Trajectory {
        poses: (0..1000)
            .map(|k| StampedPose {
                t_s: k as f64 * 0.1,
                world_from_sensor: Pose::from_parts(
                    nalgebra::Translation3::new(k as f64 * 0.1, 0.0, 0.0),
                    nalgebra::UnitQuaternion::identity(),
                ),
            })
            .collect(),
    };
    let truth = Pose::from_parts(
        nalgebra::Translation3::new(0.5, -0.3, 0.2),
        so3::exp(&Vec3::new(
            5f64.to_radians(),
            -3f64.to_radians(),
            10f64.to_radians(),
        )),
    );
    let mut solved = 0;
    for seed in 0..4 {
        let c = make_case(
            &straight,
            &CaseParams {
                a_from_b: truth,
                rot_std_rad: 0.1f64.to_radians(),
                trans_std_m: 0.01,
                seed,
                ..Default::default()
            },
        );
        for input in [c.pairs.clone(), without_covariance(&c.pairs)] {
            let sol = match calibrate(
                &input,
                &FramePair::default(),
                None,
                &HandEyeParams::default(),
            ) {
                Ok(s) => s,
                // Refusing is honest too.
                Err(_) => continue,
            };
            solved += 1;
            // Every direction the motion leaves free (all translation, the rotation about x,
            // the direction of travel, in the child's frame) is flagged: the determined subspace
            // holds only the rotations about axes across the travel direction.
            let basis = &sol.observability.observable_basis;
            assert!(
                basis.ncols() <= 2,
                "seed {seed}: {} directions determined, eigenvalues {:?}",
                basis.ncols(),
                sol.observability.information_eigenvalues
            );
            let travel_in_b = truth.rotation.inverse() * Vec3::x();
            for k in 0..basis.ncols() {
                let v = basis.column(k);
                let rot = Vec3::new(v[3], v[4], v[5]);
                assert!(
                    Vec3::new(v[0], v[1], v[2]).norm() < 0.05,
                    "seed {seed}: translation determined: {basis} {:?}",
                    sol.observability
                        .unobservable
                        .iter()
                        .map(|d| (d.label.clone(), d.direction))
                        .collect::<Vec<_>>()
                );
                assert!(
                    rot.dot(&travel_in_b).abs() < 0.05,
                    "seed {seed}: rotation about travel determined"
                );
            }
            // What it does state is right within its uncertainty.
            let e = se3::log(&(truth.inverse() * sol.a_from_b));
            let proj =
                basis * (basis.transpose() * nalgebra::DVector::from_column_slice(e.as_slice()));
            let cov = &sol.observable_covariance;
            let dcov = nalgebra::DMatrix::from_column_slice(6, 6, cov.as_slice());
            let reduced = basis.transpose() * &dcov * basis;
            let coords = basis.transpose() * &proj;
            let nees = (coords.transpose() * reduced.try_inverse().unwrap() * &coords)[(0, 0)];
            assert!(
                nees < 4.0f64.powi(2) * basis.ncols() as f64,
                "seed {seed}: NEES {nees}"
            );
        }
    }
    assert!(
        solved >= 4,
        "the case exercises the solve ({solved} of 8 runs solved)"
    );
}

/// A constant turn with the lidar 1 m off the turn's axis (the same trajectory given twice
/// is one): the rotation about the axis is undetermined, and with it b's position runs
/// round a circle about the axis. The linearisation sees only the circle's tangent; the
/// normal towards the axis must be flagged too. Before, the noise-free case printed the
/// extrinsic half a turn round that circle, 2 m off, at "± 0.0000" along the normal.
#[test]
fn a_constant_turn_flags_the_position_its_free_rotation_swings() {
    use lidarcal_core::trajectory::StampedPose;
    use lidarcal_core::{so3, Trajectory, Vec3};
    // world_from_a: on a circle of radius 1 about the world's z axis, facing outwards.
    let turn = Trajectory {
        poses: (0..600)
            .map(|k| {
                let a = 0.03 * k as f64;
                StampedPose {
                    t_s: k as f64 * 0.1,
                    world_from_sensor: Pose::from_parts(
                        nalgebra::Translation3::new(a.cos(), a.sin(), 0.0),
                        so3::exp(&Vec3::new(0.0, 0.0, a)),
                    ),
                }
            })
            .collect(),
    };
    for (seed, rot_std_deg, trans_std_m) in [(0, 0.0, 0.0), (1, 0.01, 0.001), (2, 0.01, 0.001)] {
        let c = make_case(
            &turn,
            &CaseParams {
                a_from_b: Pose::identity(),
                rot_std_rad: f64::to_radians(rot_std_deg),
                trans_std_m,
                seed,
                ..Default::default()
            },
        );
        let sol = calibrate(
            &c.pairs,
            &FramePair::default(),
            None,
            &HandEyeParams::default(),
        )
        .unwrap_or_else(|e| panic!("seed {seed}: refused: {e}"));
        let labels: Vec<String> = sol
            .observability
            .unobservable
            .iter()
            .map(|d| d.label.clone())
            .collect();
        // The turn's axis is z and passes 1 m from a along -x (b's x is along a's, whichever
        // half turn the estimate took): what is stated determined holds no translation
        // along x, the circle's normal (the tangent, y, is flagged with the rotation).
        let basis = &sol.observability.observable_basis;
        for k in 0..basis.ncols() {
            let v = basis.column(k);
            assert!(
                v[0].abs() < 0.05,
                "seed {seed}: the translation towards the turn's axis is stated determined: {basis} {labels:?}"
            );
        }
        assert!(
            sol.observability
                .unobservable
                .iter()
                .any(|d| d.follows_rotation && d.reason.contains("circle")),
            "seed {seed}: {labels:?}"
        );
    }
}
