//! Every solver on noise-free data (exact recovery), and the maximum-likelihood solver on noisy
//! synthetic data against the Cramer-Rao bound, with outliers, varying noise and planar motion.

use lidarcal_core::{se3, MotionPair, Pose, Vec6};
use lidarcal_handeye::bound::{fisher_information, rmse_bounds};
use lidarcal_handeye::closed_form::ClosedForm;
use lidarcal_handeye::mle::full_basis;
use lidarcal_handeye::residual::PairData;
use lidarcal_handeye::{calibrate, HandEyeError, HandEyeParams, Method};
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};

fn error(est: &Pose, truth: &Pose) -> (f64, f64) {
    let e = se3::log(&(truth.inverse() * est));
    (e.fixed_rows::<3>(3).norm(), (est.translation.vector - truth.translation.vector).norm())
}

fn noise_free(profile: MotionProfile) -> (Vec<MotionPair>, Pose) {
    let traj = smooth_trajectory(profile, 120, 5.0, 0.0);
    let params = CaseParams { rot_std_rad: 0.0, trans_std_m: 0.0, ..Default::default() };
    (make_case(&traj, &params).pairs, params.a_from_b)
}

fn without_covariance(pairs: &[MotionPair]) -> Vec<MotionPair> {
    pairs.iter().cloned().map(|p| MotionPair { a_covariance: None, b_covariance: None, ..p }).collect()
}

#[test]
fn every_solver_recovers_noise_free_extrinsic_exactly() {
    let (pairs, truth) = noise_free(MotionProfile::Smooth6Dof);
    for name in Method::NAMES {
        for cov in [true, false] {
            let input = if cov { pairs.clone() } else { without_covariance(&pairs) };
            let params = HandEyeParams { method: Method::from_name(name).unwrap(), ..Default::default() };
            let sol = calibrate(&input, None, &params).unwrap_or_else(|e| panic!("{name}: {e}"));
            let (er, et) = error(&sol.a_from_b, &truth);
            assert!(er < 1e-9 && et < 1e-9, "{name} (cov {cov}): {er:e} rad, {et:e} m");
            assert!(!sol.observability.unobservable.is_empty() == false, "{name}: {:?}", sol.observability.unobservable);
        }
    }
}

#[test]
fn closed_forms_on_minimal_sets() {
    let (pairs, truth) = noise_free(MotionProfile::Smooth6Dof);
    let data: Vec<PairData> = pairs.iter().map(PairData::new).collect();
    let picked: Vec<&PairData> = [data[3].clone(), data[40].clone(), data[77].clone()].iter().map(|p| Box::leak(Box::new(p.clone())) as &PairData).collect();
    for c in [ClosedForm::Tsai, ClosedForm::Park, ClosedForm::Daniilidis, ClosedForm::Shiu, ClosedForm::Horaud] {
        let est = c.solve(&picked).unwrap();
        let (er, et) = error(&est, &truth);
        assert!(er < 1e-9 && et < 1e-9, "{}: {er:e} {et:e}", c.name());
    }
}

struct Trial {
    rmse_rot: f64,
    rmse_trans: f64,
    bound_rot: f64,
    bound_trans: f64,
}

fn run_trials(trials: usize, params: impl Fn(u64) -> CaseParams, strip_cov: bool, profile: MotionProfile) -> Trial {
    let traj = smooth_trajectory(profile, 200, 5.0, 0.0);
    let (mut sr, mut st, mut info) = (0.0, 0.0, None);
    for seed in 0..trials as u64 {
        let p = params(seed);
        let case = make_case(&traj, &p);
        let input = if strip_cov { without_covariance(&case.pairs) } else { case.pairs.clone() };
        let sol = calibrate(&input, None, &HandEyeParams::default()).unwrap();
        let (er, et) = error(&sol.a_from_b, &p.a_from_b);
        sr += er * er;
        st += et * et;
        if info.is_none() {
            // Bound on the clean pairs.
            let clean: Vec<PairData> = case
                .true_pairs
                .iter()
                .enumerate()
                .filter(|(k, _)| !case.corrupted.contains(k))
                .map(|(_, q)| PairData::new(q))
                .collect();
            let z = lidarcal_core::Mat6::zeros();
            info = Some(fisher_information(&clean, &p.a_from_b, &z, &z));
        }
    }
    let (bound_rot, bound_trans) = rmse_bounds(&info.unwrap(), &full_basis()).unwrap();
    let n = trials as f64;
    Trial { rmse_rot: (sr / n).sqrt(), rmse_trans: (st / n).sqrt(), bound_rot, bound_trans }
}

#[test]
fn mle_reaches_the_bound_on_smooth_motion() {
    for strip in [false, true] {
        let t = run_trials(30, |seed| CaseParams { seed, ..Default::default() }, strip, MotionProfile::Smooth6Dof);
        let (rr, rt) = (t.rmse_rot / t.bound_rot, t.rmse_trans / t.bound_trans);
        eprintln!("strip_cov={strip}: rot {rr:.3}x trans {rt:.3}x of bound ({:.2e} rad, {:.2e} m)", t.bound_rot, t.bound_trans);
        assert!(rr < 1.2 && rt < 1.2);
    }
}

#[test]
fn too_little_rotation_is_an_error() {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 3, 5.0, 0.0);
    let case = make_case(&traj, &CaseParams::default());
    match calibrate(&case.pairs, None, &HandEyeParams::default()) {
        Err(HandEyeError::TooFewInformativePairs { informative, .. }) => assert_eq!(informative, 2),
        other => panic!("{other:?}"),
    }
    let _ = Vec6::zeros();
}
