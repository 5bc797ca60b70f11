//! Sliding motion pairs from odometry whose error drifts: the pairs' residuals are correlated
//! in time, and the stated covariance must say so (the HAC sandwich of `serial`), not shrink
//! with the number of overlapping pairs. Given the drift's shape as well, its size is
//! estimated (a variance component) beside the jitter's.

use lidarcal_core::{se3, FramePair, Mat6, MotionPair, Pose, Vec6};
use lidarcal_handeye::noise::NoiseModel;
use lidarcal_handeye::{calibrate, HandEyeParams};
use lidarcal_sim::{smooth_trajectory, MotionProfile};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// An odometry of `truth`: every step's motion carries an error (`walk`, std per axis), so the
/// error drifts, and every pose a white error (`white`) on top, as a scan-to-map match has.
fn odometry(truth: &[Pose], white: &Vec6, walk: &Vec6, rng: &mut ChaCha8Rng) -> Vec<Pose> {
    let g = Normal::new(0.0, 1.0).expect("unit normal");
    let mut noise = |std: &Vec6| se3::exp(&std.component_mul(&Vec6::from_fn(|_, _| g.sample(rng))));
    let mut drifting = truth[0];
    let mut out = vec![truth[0] * noise(white)];
    for k in 1..truth.len() {
        drifting = drifting * (truth[k - 1].inverse() * truth[k]) * noise(walk);
        out.push(drifting * noise(white));
    }
    out
}

/// The steps' random walk compounded over poses `i..i + span` (right perturbation, each step's
/// error transported to the end frame), as `lidarcal_sync` states a map-anchored pair's drift.
fn compounded(poses: &[Pose], i: usize, span: usize, walk: &Mat6) -> Mat6 {
    let end = poses[i + span];
    (i + 1..=i + span)
        .map(|k| {
            let ad = se3::adjoint(&(poses[k].inverse() * end).inverse());
            ad * walk * ad.transpose()
        })
        .sum()
}

/// Isotropic errors: the jitter's per-pose std and the walk's per-step std.
const ISOTROPIC: (Vec6, Vec6) = (
    Vec6::new(0.005, 0.005, 0.005, 0.002, 0.002, 0.002),
    Vec6::new(0.002, 0.002, 0.002, 0.0005, 0.0005, 0.0005),
);

fn case(
    seed: u64,
    a_from_b: &Pose,
    (white, walk): (Vec6, Vec6),
    drift_given: bool,
) -> Vec<MotionPair> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 600, 10.0, 0.0);
    let n = traj.poses.len();
    let truth_a: Vec<Pose> = traj.poses.iter().map(|p| p.world_from_sensor).collect();
    let truth_b: Vec<Pose> = truth_a.iter().map(|p| p * a_from_b).collect();
    let a = odometry(&truth_a, &white, &walk, &mut rng);
    let b = odometry(&truth_b, &white, &walk, &mut rng);
    // What an odometry states: the white part only, for both ends of the pair.
    let stated = Mat6::from_diagonal(&white.component_mul(&white)) * 2.0;
    let q = Mat6::from_diagonal(&walk.component_mul(&walk));
    let span = 40;
    (0..n - span)
        .map(|i| MotionPair {
            t0_s: traj.poses[i].t_s,
            t1_s: traj.poses[i + span].t_s,
            a_motion: a[i].inverse() * a[i + span],
            b_motion: b[i].inverse() * b[i + span],
            a_covariance: Some(stated),
            b_covariance: Some(stated),
            a_drift_covariance: drift_given.then(|| compounded(&a, i, span, &q)),
            b_drift_covariance: drift_given.then(|| compounded(&b, i, span, &q)),
            b_rate: None,
            b_rate_noise_gain: None,
        })
        .collect()
}

#[test]
fn stated_uncertainty_covers_drifting_errors_of_overlapping_pairs() {
    let a_from_b = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.2, -0.1, 1.2));
    let trials = 20;
    let (mut sq_err, mut std_sum, mut inflation) = (Vec6::zeros(), Vec6::zeros(), Vec::new());
    for seed in 0..trials {
        let sol = calibrate(
            &case(seed, &a_from_b, ISOTROPIC, false),
            &FramePair::default(),
            None,
            &HandEyeParams::default(),
        )
        .expect("a well-excited case calibrates");
        let e = se3::log(&(a_from_b.inverse() * sol.a_from_b));
        sq_err += e.component_mul(&e);
        std_sum += sol.covariance.diagonal().map(f64::sqrt);
        inflation.push(sol.correlation_inflation);
    }
    // Per axis, the error's RMS over the trials against the mean stated standard deviation.
    // Each pose is in 80 overlapping pairs: the noise model alone states several times too
    // little (the inflation); with the sandwich the two agree. (Not the NEES: the sandwich
    // is estimated from the few independent spans of one 60 s run, and inverting a 6x6 matrix
    // estimated from a dozen effective samples inflates the NEES well above 6 even when every
    // axis is right.)
    let n = trials as f64;
    let ratio = (sq_err / n).map(f64::sqrt).component_div(&(std_sum / n));
    let min_inflation = inflation.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!(
        "error RMS / stated std per axis (x y z rx ry rz): {:.2?}; inflation over the noise model {:.1}-{:.1}",
        ratio.as_slice(),
        min_inflation,
        inflation.iter().copied().fold(0.0, f64::max)
    );
    assert!(min_inflation > 2.0, "inflation {inflation:?}");
    for (axis, r) in ratio.iter().enumerate() {
        assert!(
            (0.6..1.6).contains(r),
            "axis {axis}: error / stated std {r:.2} ({ratio:?})"
        );
    }
}

#[test]
fn a_given_drift_is_sized_from_the_residuals_and_improves_the_estimate() {
    let a_from_b = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.2, -0.1, 1.2));
    // Anisotropic, each in its own way, as an odometry's are (an isotropic jitter would be
    // the isotropic unmodelled part of the noise model, and the two could not be told apart).
    let errors = (
        Vec6::new(0.008, 0.003, 0.005, 0.001, 0.003, 0.002),
        Vec6::new(0.001, 0.003, 0.002, 0.0008, 0.0003, 0.0005),
    );
    let trials = 30;
    let (mut sq_err, mut sq_err_without, mut std_sum) =
        (Vec6::zeros(), Vec6::zeros(), Vec6::zeros());
    let mut factors = Vec::new();
    for seed in 0..trials {
        let params = HandEyeParams::default();
        let sol = calibrate(
            &case(seed, &a_from_b, errors, true),
            &FramePair::default(),
            None,
            &params,
        )
        .expect("a well-excited case calibrates");
        let e = se3::log(&(a_from_b.inverse() * sol.a_from_b));
        sq_err += e.component_mul(&e);
        std_sum += sol.covariance.diagonal().map(f64::sqrt);
        let without = calibrate(
            &case(seed, &a_from_b, errors, false),
            &FramePair::default(),
            None,
            &params,
        )
        .expect("a well-excited case calibrates");
        let e = se3::log(&(a_from_b.inverse() * without.a_from_b));
        sq_err_without += e.component_mul(&e);
        let NoiseModel::Given {
            variance_factor,
            drift_factor,
            ..
        } = sol.noise
        else {
            panic!("covariances were given");
        };
        factors.push((variance_factor, drift_factor));
    }
    let n = trials as f64;
    let rms = |v: &Vec6| (v / n).map(f64::sqrt);
    let ratio = rms(&sq_err).component_div(&(std_sum / n));
    let drift = factors.iter().map(|f| f.1).sum::<f64>() / n;
    eprintln!(
        "(jitter, drift) factors per trial (1, 1 true): {factors:.2?}\n\
         error RMS per axis with the drift modelled {:.1?} mm/mrad, without {:.1?}\n\
         error RMS / stated std per axis {:.2?}",
        (rms(&sq_err) * 1e3).as_slice(),
        (rms(&sq_err_without) * 1e3).as_slice(),
        ratio.as_slice()
    );
    // The walk dominates a 4 s pair here (40 steps), so its factor is well determined; the
    // jitter's, a small part of each residual, is not (0-0.7 over the trials, spread against
    // the isotropic parts), and is only reported.
    assert!((0.7..1.6).contains(&drift), "drift factor {factors:?}");
    let (rot, trans) = (
        |v: &Vec6| v.fixed_rows::<3>(3).sum(),
        |v: &Vec6| v.fixed_rows::<3>(0).sum(),
    );
    assert!(
        rot(&sq_err) <= rot(&sq_err_without) && trans(&sq_err) <= 1.05 * trans(&sq_err_without),
        "modelling the drift made the estimate worse: {sq_err:?} against {sq_err_without:?}"
    );
    for (axis, r) in ratio.iter().enumerate() {
        assert!(
            (0.6..1.6).contains(r),
            "axis {axis}: error / stated std {r:.2} ({ratio:?})"
        );
    }
}
