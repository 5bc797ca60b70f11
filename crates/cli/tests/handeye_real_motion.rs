//! Acceptance of the hand-eye stage on real motion (`../shared/data/evo_testdata`): a second
//! sensor is made from each real trajectory with a known extrinsic and per-step noise of
//! 0.1 deg / 5 mm (200 poses at 5 Hz, re-based at the first pose), and the default method's
//! RMSE over 50 trials is compared with the Cramer-Rao bound of the consecutive-pair model.

mod common;

use common::{data_dir, pose_error, resample};
use lidarcal_core::{se3, FramePair, Mat6, MotionPair, Trajectory, Vec6};
use lidarcal_handeye::bound::{fisher_information, rmse_bounds};
use lidarcal_handeye::mle::full_basis;
use lidarcal_handeye::residual::PairData;
use lidarcal_handeye::{calibrate, HandEyeParams};
use lidarcal_io::read_trajectory;
use lidarcal_sim::{make_case, CaseParams};
use nalgebra::DMatrix;

const TRIALS: u64 = 50;

fn load(file: &str) -> Option<Trajectory> {
    let dir = data_dir()?;
    let (traj, _) =
        read_trajectory(&dir.join("evo_testdata").join(file), None, None).expect("read");
    Some(resample(&traj, 200, 5.0))
}

fn load_kitti() -> Option<Trajectory> {
    let dir = data_dir()?.join("evo_testdata");
    let (traj, _) = read_trajectory(
        &dir.join("KITTI_00_gt.txt"),
        None,
        Some(&dir.join("KITTI_00_gt_times.txt")),
    )
    .expect("read");
    Some(resample(&traj, 200, 5.0))
}

fn strip(pairs: &[MotionPair]) -> Vec<MotionPair> {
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

struct Stats {
    rot: f64,
    trans: f64,
    bound_rot: f64,
    bound_trans: f64,
}

impl Stats {
    fn ratios(&self) -> (f64, f64) {
        (self.rot / self.bound_rot, self.trans / self.bound_trans)
    }
}

/// RMSE over trials of the error projected on `basis` (all six directions by default), and
/// the bound on the same subspace computed from the clean true pairs.
fn trials(
    traj: &Trajectory,
    case: impl Fn(u64) -> CaseParams,
    with_cov: bool,
    basis: Option<DMatrix<f64>>,
) -> Stats {
    let (mut sr, mut st, mut br, mut bt) = (0.0, 0.0, 0.0, 0.0);
    let basis_or_full = basis.clone().unwrap_or_else(full_basis);
    for seed in 0..TRIALS {
        let p = case(seed + 100);
        let c = make_case(traj, &p);
        let input = if with_cov {
            c.pairs.clone()
        } else {
            strip(&c.pairs)
        };
        let sol = calibrate(
            &input,
            &FramePair::default(),
            None,
            &HandEyeParams::default(),
        )
        .expect("calibrate");
        match &basis {
            None => {
                let (er, et) = pose_error(&sol.a_from_b, &p.a_from_b);
                sr += er * er;
                st += et * et;
            }
            Some(b) => {
                let e = se3::log(&(p.a_from_b.inverse() * sol.a_from_b));
                let proj = b * (b.transpose() * nalgebra::DVector::from_column_slice(e.as_slice()));
                sr += proj.rows(3, 3).norm_squared();
                st += proj.rows(0, 3).norm_squared();
            }
        }
        // The bound of this trial's clean pairs (the corrupted ones differ from trial to trial).
        let clean: Vec<PairData> = c
            .true_pairs
            .iter()
            .enumerate()
            .filter(|(k, _)| !c.corrupted.contains(k))
            .map(|(_, q)| PairData::new(q))
            .collect();
        let info = fisher_information(&clean, &p.a_from_b, &Mat6::zeros(), &Mat6::zeros());
        let (r, t) = rmse_bounds(&info, &basis_or_full).unwrap();
        br += r * r;
        bt += t * t;
    }
    let n = TRIALS as f64;
    Stats {
        rot: (sr / n).sqrt(),
        trans: (st / n).sqrt(),
        bound_rot: (br / n).sqrt(),
        bound_trans: (bt / n).sqrt(),
    }
}

fn report(name: &str, s: &Stats) {
    let (r, t) = s.ratios();
    eprintln!(
        "{name}: rmse {:.4} deg / {:.2} mm, bound {:.4} deg / {:.2} mm, ratio {r:.3} / {t:.3}",
        s.rot.to_degrees(),
        s.trans * 1e3,
        s.bound_rot.to_degrees(),
        s.bound_trans * 1e3
    );
}

#[test]
fn six_dof_motion_reaches_the_bound_with_and_without_covariances() {
    for file in ["V102_groundtruth.csv", "fr2_desk_groundtruth.txt"] {
        let Some(traj) = load(file) else { return };
        for with_cov in [true, false] {
            let s = trials(
                &traj,
                |seed| CaseParams {
                    seed,
                    ..Default::default()
                },
                with_cov,
                None,
            );
            report(&format!("{file} cov={with_cov}"), &s);
            let (r, t) = s.ratios();
            assert!(
                r <= 1.15 && t <= 1.15,
                "{file} cov={with_cov}: {r:.3} / {t:.3}"
            );
        }
    }
}

#[test]
fn twenty_percent_corrupted_motions_do_not_move_the_answer() {
    for file in ["V102_groundtruth.csv", "fr2_desk_groundtruth.txt"] {
        let Some(traj) = load(file) else { return };
        for with_cov in [true, false] {
            let s = trials(
                &traj,
                |seed| CaseParams {
                    seed,
                    outlier_fraction: 0.2,
                    ..Default::default()
                },
                with_cov,
                None,
            );
            report(&format!("{file} 20% outliers cov={with_cov}"), &s);
            let (r, t) = s.ratios();
            assert!(
                r <= 1.5 && t <= 1.5,
                "{file} outliers cov={with_cov}: {r:.3} / {t:.3}"
            );
        }
    }
}

#[test]
fn weighting_by_covariance_pays_when_noise_varies() {
    for file in ["V102_groundtruth.csv", "fr2_desk_groundtruth.txt"] {
        let Some(traj) = load(file) else { return };
        // Noise level varying smoothly between 1x and 10x over the run.
        let scale: Vec<f64> = (0..199)
            .map(|k| 10f64.powf(0.5 + 0.5 * (k as f64 * std::f64::consts::TAU / 50.0).sin()))
            .collect();
        let case = |seed| CaseParams {
            seed,
            noise_scale: Some(scale.clone()),
            ..Default::default()
        };
        let weighted = trials(&traj, case, true, None);
        let unweighted = trials(&traj, case, false, None);
        report(&format!("{file} varying noise, weighted"), &weighted);
        report(&format!("{file} varying noise, unweighted"), &unweighted);
        assert!(weighted.rot < unweighted.rot && weighted.trans < unweighted.trans);
        let (r, t) = weighted.ratios();
        assert!(r <= 1.2 && t <= 1.2, "{file}: {r:.3} / {t:.3}");
    }
}

#[test]
fn planar_kitti_marks_the_vertical_and_meets_the_bound_elsewhere() {
    let Some(traj) = load_kitti() else { return };
    let params = CaseParams {
        seed: 5,
        ..Default::default()
    };
    let c = make_case(&traj, &params);
    let sol = calibrate(
        &c.pairs,
        &FramePair::default(),
        None,
        &HandEyeParams::default(),
    )
    .expect("calibrate");
    let labels: Vec<&str> = sol
        .observability
        .unobservable
        .iter()
        .map(|d| d.label.as_str())
        .collect();
    eprintln!("KITTI unobservable: {labels:?}");
    assert_eq!(labels.len(), 1, "{labels:?}");
    assert!(
        labels[0].starts_with("translation along y")
            || labels[0].starts_with("translation along -y"),
        "{labels:?}"
    );
    // Held at the initial guess: the reported translation along lidar_a's y equals the initial guess's.
    let (ty, ty0) = (
        sol.a_from_b.translation.vector.y,
        sol.initial_a_from_b.translation.vector.y,
    );
    assert!((ty - ty0).abs() < 5e-3, "{ty} vs initial {ty0}");
    // Observable components within 1.3x of their bound: the bound's basis drops the weakest
    // direction of the true information.
    let clean: Vec<PairData> = c.true_pairs.iter().map(PairData::new).collect();
    let info = fisher_information(&clean, &params.a_from_b, &Mat6::zeros(), &Mat6::zeros());
    let eig = info.symmetric_eigen();
    let weakest = eig.eigenvalues.imin();
    let cols: Vec<Vec6> = (0..6)
        .filter(|&k| k != weakest)
        .map(|k| eig.eigenvectors.column(k).into_owned())
        .collect();
    let basis = DMatrix::from_fn(6, 5, |r, k| cols[k][r]);
    for with_cov in [true, false] {
        let s = trials(
            &traj,
            |seed| CaseParams {
                seed,
                ..Default::default()
            },
            with_cov,
            Some(basis.clone()),
        );
        report(&format!("KITTI 00 observable part cov={with_cov}"), &s);
        let (r, t) = s.ratios();
        assert!(
            r <= 1.3 && t <= 1.3,
            "KITTI cov={with_cov}: {r:.3} / {t:.3}"
        );
    }
}

/// A held direction that is not exactly along an axis leaks into the others: on KITTI 00 (a
/// car, the height held) the summary's ± on the other translation axes include that leak and
/// say so, instead of the observable part alone (0.012-0.014 m before).
#[test]
fn the_summary_uncertainty_includes_what_a_held_direction_leaks() {
    let Some(d) = data_dir() else { return };
    let evo = d.join("evo_testdata");
    let p = |f: &str| evo.join(f).to_string_lossy().into_owned();
    let o = common::lidarcal(&[
        "handeye",
        "--a",
        &p("KITTI_00_gt.txt"),
        "--times-a",
        &p("KITTI_00_gt_times.txt"),
        "--b",
        &p("KITTI_00_ORB.txt"),
        "--times-b",
        &p("KITTI_00_gt_times.txt"),
    ]);
    let t = common::text(&o);
    assert!(o.status.success(), "{t}");
    let line = t.lines().find(|l| l.contains("translation [m]")).unwrap();
    assert!(
        line.contains("NOT DETERMINED") && line.contains(" m*"),
        "{t}"
    );
    assert!(
        t.contains("mostly what the undetermined direction leaks"),
        "{t}"
    );
}

/// A KITTI pose file without its times is never paired silently with stamped poses (it gave
/// "assumed 10 Hz from t = 0" and a translation 8x the truth before).
#[test]
fn made_up_times_are_not_paired_with_real_stamps() {
    let Some(d) = data_dir() else { return };
    let evo = d.join("evo_testdata");
    let p = |f: &str| evo.join(f).to_string_lossy().into_owned();
    let o = common::lidarcal(&[
        "handeye",
        "--a",
        &p("KITTI_00_gt.txt"),
        "--b",
        &p("KITTI_00_ORB.txt"),
        "--times-b",
        &p("KITTI_00_gt_times.txt"),
    ]);
    let t = common::text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(
        t.contains("has no times") && t.contains("KITTI_00_gt.txt") && t.contains("--times-a"),
        "{t}"
    );
}

/// The association tolerance never changes the method: on the ethz robot arm, `--max-dt
/// 0.02` switched to nearest stamps and moved roll from -91 to -128 deg before.
#[test]
fn the_association_tolerance_does_not_change_the_answer() {
    let Some(d) = data_dir() else { return };
    let arm = d.join("ethz_hand_eye/robot_arm_w_color_camera_real/robot_arm");
    let p = |f: &str| arm.join(f).to_string_lossy().into_owned();
    let (a, b) = (
        p("robot_arm_complete_bag_color_and_ir_base_link_sr300_hinge.csv"),
        p("robot_arm_complete_bag_color_and_ir_target_ir.csv"),
    );
    let run = |dt: &str| {
        let o = common::lidarcal(&["handeye", "--a", &a, "--b", &b, "--max-dt", dt, "--json"]);
        assert!(o.status.success(), "{}", common::text(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v["rotation_xyzw"].clone()
    };
    assert_eq!(run("0.001"), run("0.02"));
}

/// A clock offset: fr2_desk's second sensor 50 ms late (it gave roll 19.7 deg, truth 5, and
/// no warning when the offset was neither modelled nor estimated). Fixed at zero, the run
/// names the offset as a likely cause; estimated (the default), it is found, with the
/// extrinsic.
#[test]
fn a_clock_offset_is_estimated_or_named_when_fixed() {
    use lidarcal_core::trajectory::StampedPose;
    let Some(dir) = data_dir() else { return };
    let (traj, _) = read_trajectory(
        &dir.join("evo_testdata/fr2_desk_groundtruth.txt"),
        None,
        None,
    )
    .expect("read");
    // 30 Hz ground truth as the motion; b's stamps 50 ms late.
    let truth_a = resample(&traj, 600, 30.0);
    let case = make_case(
        &truth_a,
        &CaseParams {
            rot_std_rad: 0.02f64.to_radians(),
            trans_std_m: 0.001,
            ..Default::default()
        },
    );
    let tmp = tempfile::tempdir().unwrap();
    let (pa, pb) = (tmp.path().join("a.tum"), tmp.path().join("b.tum"));
    lidarcal_io::write_tum(&pa, &case.a).unwrap();
    let run = |shift: f64, extra: &[&str]| {
        let late = Trajectory {
            poses: case
                .b
                .poses
                .iter()
                .map(|p| StampedPose {
                    t_s: p.t_s + shift,
                    ..*p
                })
                .collect(),
        };
        lidarcal_io::write_tum(&pb, &late).unwrap();
        let mut args = vec![
            "handeye",
            "--a",
            pa.to_str().unwrap(),
            "--b",
            pb.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = common::lidarcal(&args);
        assert!(o.status.success(), "{}", common::text(&o));
        if let Ok(keep) = std::env::var("LIDARCAL_KEEP_OFFSET_CASE") {
            std::fs::copy(&pa, format!("{keep}/a.tum")).unwrap();
            std::fs::copy(&pb, format!("{keep}/b.tum")).unwrap();
        }
        o
    };
    let warning = "a clock offset the association does not model";
    let late = common::text(&run(0.05, &["--time-offset", "0"]));
    assert!(late.contains(warning), "{late}");
    let on_time = common::text(&run(0.0, &["--time-offset", "0"]));
    assert!(!on_time.contains(warning), "{on_time}");
    let est: serde_json::Value = serde_json::from_slice(&run(0.05, &["--json"]).stdout).unwrap();
    let d = est["time_offset_s"].as_f64().unwrap();
    let sd = est["time_offset_std_s"].as_f64().unwrap();
    assert!((d - 0.05).abs() < 4.0 * sd && sd < 2e-3, "{d} +- {sd}");
    let truth = CaseParams::default().a_from_b;
    let q = &est["rotation_xyzw"];
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[3].as_f64().unwrap(),
        q[0].as_f64().unwrap(),
        q[1].as_f64().unwrap(),
        q[2].as_f64().unwrap(),
    ));
    // Within about 4 standard deviations (0.13 deg per axis), against 14.7 deg off before.
    assert!(q.angle_to(&truth.rotation).to_degrees() < 0.5, "{est}");
}
