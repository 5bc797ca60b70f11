//! Sliding motion pairs from odometry whose error drifts: the pairs' residuals are correlated
//! in time, and the stated covariance must say so (the HAC sandwich of `serial`), not shrink
//! with the number of overlapping pairs.

use lidarcal_core::{se3, Mat6, MotionPair, Pose, Vec6};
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

fn case(seed: u64, a_from_b: &Pose) -> Vec<MotionPair> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 600, 10.0, 0.0);
    let n = traj.poses.len();
    let white = Vec6::new(0.005, 0.005, 0.005, 0.002, 0.002, 0.002);
    let walk = Vec6::new(0.002, 0.002, 0.002, 0.0005, 0.0005, 0.0005);
    let truth_a: Vec<Pose> = traj.poses.iter().map(|p| p.world_from_sensor).collect();
    let truth_b: Vec<Pose> = truth_a.iter().map(|p| p * a_from_b).collect();
    let a = odometry(&truth_a, &white, &walk, &mut rng);
    let b = odometry(&truth_b, &white, &walk, &mut rng);
    // What an odometry states: the white part only, for both ends of the pair.
    let stated = Mat6::from_diagonal(&white.component_mul(&white)) * 2.0;
    let span = 40;
    (0..n - span)
        .map(|i| MotionPair {
            t0_s: traj.poses[i].t_s,
            t1_s: traj.poses[i + span].t_s,
            a_motion: a[i].inverse() * a[i + span],
            b_motion: b[i].inverse() * b[i + span],
            a_covariance: Some(stated),
            b_covariance: Some(stated),
        })
        .collect()
}

#[test]
fn stated_uncertainty_covers_drifting_errors_of_overlapping_pairs() {
    let a_from_b = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.2, -0.1, 1.2));
    let trials = 20;
    let (mut sq_err, mut std_sum, mut inflation) = (Vec6::zeros(), Vec6::zeros(), Vec::new());
    for seed in 0..trials {
        let sol = calibrate(&case(seed, &a_from_b), None, &HandEyeParams::default())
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
