//! `lidarcal handeye` and `lidarcal demo` end to end, through the binary: output files, exit
//! codes and the messages users see on bad input.

mod common;

use common::{lidarcal, s, text};
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::Trajectory;
use lidarcal_io::covariance::{write_covariances, StampedCovariance};
use lidarcal_io::write_tum;
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};
use std::path::{Path, PathBuf};

/// Write a case to `dir` and return the paths (a.tum, b.tum, a.cov, b.cov).
fn write_case(dir: &Path, profile: MotionProfile, n: usize, shift_b_s: f64) -> [PathBuf; 4] {
    let traj = smooth_trajectory(profile, n, 5.0, 100.0);
    let case = make_case(&traj, &CaseParams::default());
    let shifted = Trajectory {
        poses: case
            .b
            .poses
            .iter()
            .map(|p| StampedPose {
                t_s: p.t_s + shift_b_s,
                ..*p
            })
            .collect(),
    };
    let paths = ["a.tum", "b.tum", "a.cov", "b.cov"].map(|f| dir.join(f));
    write_tum(&paths[0], &case.a).unwrap();
    write_tum(&paths[1], &shifted).unwrap();
    for (k, path) in paths[2..].iter().enumerate() {
        let rows: Vec<StampedCovariance> = case
            .pairs
            .iter()
            .map(|p| StampedCovariance {
                t_s: p.t1_s + if k == 1 { shift_b_s } else { 0.0 },
                covariance: if k == 0 {
                    p.a_covariance
                } else {
                    p.b_covariance
                }
                .unwrap(),
            })
            .collect();
        write_covariances(path, &rows).unwrap();
    }
    paths
}

#[test]
fn handeye_writes_the_result_schema_and_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, ca, cb] = write_case(dir.path(), MotionProfile::Smooth6Dof, 150, 0.0);
    let out = dir.path().join("result.json");
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&ca),
        "--cov-b",
        s(&cb),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("lidar_b in lidar_a (method mle)") && t.contains("all 6 directions determined"),
        "{t}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    for key in [
        "parent_frame",
        "child_frame",
        "translation_m",
        "rotation_xyzw",
        "rotation_rpy_deg",
        "time_offset_s",
        "covariance",
        "observability",
        "method",
        "pairs",
        "loop_consistency",
    ] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    assert_eq!(json["observability"]["degenerate"], false);
    assert_eq!(json["covariance"].as_array().unwrap().len(), 6);
    for key in [
        "used",
        "rejected_by_covariance",
        "rejected_as_outliers",
        "uninformative",
    ] {
        assert!(json["pairs"].get(key).is_some(), "missing pairs.{key}");
    }
    for key in [
        "rmse_rot_rad",
        "rmse_trans_m",
        "weighted_rmse_rot",
        "weighted_rmse_trans",
        "initial",
        "final",
    ] {
        assert!(
            json["loop_consistency"].get(key).is_some(),
            "missing loop_consistency.{key}"
        );
    }
    let t = json["translation_m"].as_array().unwrap();
    assert!((t[0].as_f64().unwrap() - 0.3).abs() < 0.02, "{t:?}");
}

#[test]
fn every_method_runs_and_unknown_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, _, _] = write_case(dir.path(), MotionProfile::Smooth6Dof, 100, 0.0);
    for m in ["mle", "tsai", "park", "daniilidis", "shiu", "horaud"] {
        let o = lidarcal(&[
            "handeye",
            "--a",
            s(&a),
            "--b",
            s(&b),
            "--method",
            m,
            "--json",
        ]);
        assert!(o.status.success(), "{m}: {}", text(&o));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(json["method"], m);
    }
    let o = lidarcal(&["handeye", "--a", s(&a), "--b", s(&b), "--method", "magic"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("unknown --method 'magic'") && text(&o).contains("daniilidis"));
}

#[test]
fn planar_motion_is_degenerate_but_succeeds_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, ca, cb] = write_case(dir.path(), MotionProfile::Planar, 150, 0.0);
    let out = dir.path().join("r.json");
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&ca),
        "--cov-b",
        s(&cb),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("NOT DETERMINED") && text(&o).contains("planar motion"),
        "{}",
        text(&o)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(json["observability"]["degenerate"], true);
    assert_eq!(
        json["observability"]["unobservable"][0]["label"],
        "translation along z of lidar_a"
    );
    // The file says what its numbers mean: the direction in the frame its label names, the
    // covariance's frame, and the covariance a ROS PoseWithCovariance carries (parent frame).
    let u = &json["observability"]["unobservable"][0];
    assert_eq!(u["frame"], "lidar_a");
    assert!(u["direction"][2].as_f64().unwrap().abs() > 0.99, "{u}");
    assert_eq!(json["covariance_frame"], "lidar_b");
    let ros_zz = json["covariance_ros"][2][2].as_f64().unwrap();
    assert!(
        ros_zz >= 99.0,
        "the held height is unknown in the parent frame too: {ros_zz}"
    );
    // A prior sets the undetermined height.
    let prior = dir.path().join("prior.json");
    let mut p = json.clone();
    p["translation_m"][2] = serde_json::json!(0.15);
    std::fs::write(&prior, p.to_string()).unwrap();
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--prior",
        s(&prior),
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        (r["translation_m"][2].as_f64().unwrap() - 0.15).abs() < 0.01,
        "{}",
        r["translation_m"]
    );
}

#[test]
fn bad_inputs_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, ca, _] = write_case(dir.path(), MotionProfile::Smooth6Dof, 60, 0.0);
    // A failure comes after what reading fixed: a straight drive, out of order, a stamp twice.
    let straight = dir.path().join("straight.tum");
    std::fs::write(
        &straight,
        "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n0.5 0.5 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n",
    )
    .unwrap();
    let o = lidarcal(&["handeye", "--a", s(&straight), "--b", s(&straight)]);
    let t = text(&o);
    let warned = t.find("warning: ").unwrap_or(usize::MAX);
    let failed = t.find("error: ").unwrap_or(0);
    assert!(
        !o.status.success()
            && t.contains("not in time order; sorted")
            && t.contains("repeated stamp dropped")
            && warned < failed,
        "{t}"
    );
    // Missing file.
    let o = lidarcal(&["handeye", "--a", "/no/such/a.tum", "--b", s(&b)]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("/no/such/a.tum: cannot read"),
        "{}",
        text(&o)
    );
    // An output in a missing folder is refused before any work, and an OS error is told once.
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--out",
        "/no/such/dir/r.json",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("the folder /no/such/dir does not exist"),
        "{}",
        text(&o)
    );
    let o = lidarcal(&["handeye", "--a", "/no/such/a.tum", "--b", s(&b)]);
    assert_eq!(
        text(&o).matches("No such file or directory").count(),
        1,
        "{}",
        text(&o)
    );
    // Malformed line.
    let bad = dir.path().join("bad.tum");
    std::fs::write(
        &bad,
        format!("{}1.0 2.0 3.0\n", std::fs::read_to_string(&a).unwrap()),
    )
    .unwrap();
    let o = lidarcal(&["handeye", "--a", s(&bad), "--b", s(&b)]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("bad.tum:62: 3 fields, expected 8"),
        "{}",
        text(&o)
    );
    // No time overlap with the clock offset fixed at zero ...
    let dir2 = tempfile::tempdir().unwrap();
    let [a2, b2, _, _] = write_case(dir2.path(), MotionProfile::Smooth6Dof, 60, 1000.0);
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a2),
        "--b",
        s(&b2),
        "--time-offset",
        "0",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no time overlap"), "{}", text(&o));
    // ... but estimated (the default), b's clock 1000 s ahead is found.
    let o = lidarcal(&["handeye", "--a", s(&a2), "--b", s(&b2), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let d = r["time_offset_s"].as_f64().unwrap();
    assert!((d - 1000.0).abs() < 1e-3, "{d}");
    // Fewer than 3 informative pairs.
    let dir3 = tempfile::tempdir().unwrap();
    let [a3, b3, _, _] = write_case(dir3.path(), MotionProfile::Smooth6Dof, 3, 0.0);
    let o = lidarcal(&["handeye", "--a", s(&a3), "--b", s(&b3)]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("only 2 of 2 motion pairs rotate") && text(&o).contains("at least 3"),
        "{}",
        text(&o)
    );
    // A covariance file for the wrong trajectory.
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&ca),
        "--cov-b",
        s(&ca),
    ]);
    assert!(o.status.success(), "same stamps: accepted ({})", text(&o));
    let shifted = dir.path().join("shifted.cov");
    let rows = lidarcal_io::covariance::read_covariances(&ca).unwrap();
    let moved: Vec<StampedCovariance> = rows
        .iter()
        .map(|r| StampedCovariance {
            t_s: r.t_s + 0.05,
            ..*r
        })
        .collect();
    write_covariances(&shifted, &moved).unwrap();
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&shifted),
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("no row matches a pose stamp"),
        "{}",
        text(&o)
    );
    // Bad option values.
    let o = lidarcal(&["handeye", "--a", s(&a), "--b", s(&b), "--max-dt=-1"]);
    assert!(
        !o.status.success()
            && text(&o).contains("--max-dt (association.max_dt_s): must be a positive number")
    );
    let o = lidarcal(&["handeye", "--a", s(&a), "--b", s(&b), "--format", "xyz"]);
    assert!(!o.status.success() && text(&o).contains("unknown --format 'xyz'"));
}

#[test]
fn duplicate_and_unsorted_stamps_are_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, _, _] = write_case(dir.path(), MotionProfile::Smooth6Dof, 80, 0.0);
    let content = std::fs::read_to_string(&a).unwrap();
    let mut lines: Vec<&str> = content.lines().collect();
    lines.swap(10, 11);
    let dup = lines[20].to_string();
    lines.insert(21, &dup);
    let a_bad = dir.path().join("a_bad.tum");
    std::fs::write(&a_bad, lines.join("\n")).unwrap();
    let o = lidarcal(&["handeye", "--a", s(&a_bad), "--b", s(&b)]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("not in time order; sorted")
            && t.contains("1 poses with a repeated stamp dropped"),
        "{t}"
    );
}

#[test]
fn different_rates_are_interpolated() {
    let dir = tempfile::tempdir().unwrap();
    let traj_a = smooth_trajectory(MotionProfile::Smooth6Dof, 150, 5.0, 50.0);
    let params = CaseParams {
        rot_std_rad: 0.0,
        trans_std_m: 0.0,
        ..Default::default()
    };
    // b at 7 Hz: its poses are the exact truth of b at those instants.
    let traj_b_world = smooth_trajectory(MotionProfile::Smooth6Dof, 210, 7.0, 50.0);
    let x = params.a_from_b;
    let b = Trajectory {
        poses: traj_b_world
            .poses
            .iter()
            .map(|p| StampedPose {
                t_s: p.t_s,
                world_from_sensor: p.world_from_sensor * x,
            })
            .collect(),
    };
    let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
    write_tum(&pa, &traj_a).unwrap();
    write_tum(&pb, &b).unwrap();
    let o = lidarcal(&["handeye", "--a", s(&pa), "--b", s(&pb), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("interpolated on SE(3)"), "{}", text(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = r["translation_m"].as_array().unwrap();
    // Interpolating 7 Hz poses of smooth motion is accurate to millimetres.
    assert!(
        (t[0].as_f64().unwrap() - 0.3).abs() < 0.01 && (t[1].as_f64().unwrap() + 0.2).abs() < 0.01,
        "{t:?}"
    );
}

#[test]
fn pair_interval_spaces_the_motion_pairs() {
    let dir = tempfile::tempdir().unwrap();
    // 50 Hz poses: consecutive motions rotate little; 0.2 s pairs rotate ten times more.
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 500, 50.0, 10.0);
    let params = CaseParams {
        rot_std_rad: 0.0,
        trans_std_m: 0.0,
        ..Default::default()
    };
    let case = make_case(&traj, &params);
    let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
    write_tum(&pa, &case.a).unwrap();
    write_tum(&pb, &case.b).unwrap();
    let run = |interval: &str| -> serde_json::Value {
        let o = lidarcal(&[
            "handeye",
            "--a",
            s(&pa),
            "--b",
            s(&pb),
            "--pair-interval",
            interval,
            "--time-offset",
            "0",
            "--json",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let all = |r: &serde_json::Value| {
        [
            "used",
            "rejected_by_covariance",
            "rejected_as_outliers",
            "uninformative",
        ]
        .iter()
        .map(|k| r["pairs"][k].as_u64().unwrap())
        .sum::<u64>()
    };
    let (consecutive, spaced) = (run("0"), run("0.2"));
    assert_eq!(all(&consecutive), 499);
    // One pair starting at every pose that has a pose 0.2 s (10 steps) after it.
    assert_eq!(all(&spaced), 490);
    let t = spaced["translation_m"].as_array().unwrap();
    assert!((t[0].as_f64().unwrap() - 0.3).abs() < 1e-6, "{t:?}");
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&pa),
        "--b",
        s(&pb),
        "--pair-interval=-1",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("--pair-interval (pairs.interval_s): must be"),
        "{}",
        text(&o)
    );
}

#[test]
fn mis_scaled_covariances_are_named_as_the_likely_cause() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, ca, cb] = write_case(dir.path(), MotionProfile::Smooth6Dof, 150, 0.0);
    // Covariances 1e4 too small (a standard deviation 100x too small: metres taken for
    // centimetres, say).
    for path in [&ca, &cb] {
        let rows: Vec<StampedCovariance> = lidarcal_io::covariance::read_covariances(path)
            .unwrap()
            .into_iter()
            .map(|r| StampedCovariance {
                covariance: r.covariance * 1e-4,
                ..r
            })
            .collect();
        write_covariances(path, &rows).unwrap();
    }
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&ca),
        "--cov-b",
        s(&cb),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("what the given motion covariances predict")
            && text(&o).contains("other units"),
        "{}",
        text(&o)
    );
    // ... and result.json carries it.
    let out = dir.path().join("r.json");
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&ca),
        "--cov-b",
        s(&cb),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(
        json["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains("covariances predict")),
        "{json}"
    );
    // As given, no such warning.
    let [a, b, ca, cb] = write_case(dir.path(), MotionProfile::Smooth6Dof, 150, 0.0);
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--cov-a",
        s(&ca),
        "--cov-b",
        s(&cb),
    ]);
    assert!(!text(&o).contains("covariances predict"), "{}", text(&o));
}

/// Driving straight, through the command line, with and without a pair interval: no
/// translation and no rotation about the direction of travel is stated as determined (before:
/// "all 6 directions determined" and `x -5.58 ± 0.24 m` with `--pair-interval 3`).
#[test]
fn driving_straight_is_not_a_confident_answer() {
    let dir = tempfile::tempdir().unwrap();
    let straight = Trajectory {
        poses: (0..1000)
            .map(|k| StampedPose {
                t_s: 100.0 + k as f64 * 0.1,
                world_from_sensor: lidarcal_core::Pose::from_parts(
                    nalgebra::Translation3::new(k as f64 * 0.1, 0.0, 0.0),
                    nalgebra::UnitQuaternion::identity(),
                ),
            })
            .collect(),
    };
    let truth = lidarcal_core::Pose::from_parts(
        nalgebra::Translation3::new(0.5, -0.3, 0.2),
        lidarcal_core::so3::exp(&lidarcal_core::Vec3::new(
            5f64.to_radians(),
            -3f64.to_radians(),
            10f64.to_radians(),
        )),
    );
    let mut solved = 0;
    for seed in 0..3 {
        let case = make_case(
            &straight,
            &CaseParams {
                a_from_b: truth,
                rot_std_rad: 0.1f64.to_radians(),
                trans_std_m: 0.01,
                seed,
                ..Default::default()
            },
        );
        let (pa, pb) = (dir.path().join("a.tum"), dir.path().join("b.tum"));
        write_tum(&pa, &case.a).unwrap();
        write_tum(&pb, &case.b).unwrap();
        for interval in ["0", "3"] {
            let o = lidarcal(&[
                "handeye",
                "--a",
                s(&pa),
                "--b",
                s(&pb),
                "--pair-interval",
                interval,
                "--json",
            ]);
            if !o.status.success() {
                continue; // a refusal with a message is honest too
            }
            solved += 1;
            if let Ok(keep) = std::env::var("LIDARCAL_KEEP_STRAIGHT") {
                std::fs::copy(&pa, format!("{keep}/a{seed}.tum")).unwrap();
                std::fs::copy(&pb, format!("{keep}/b{seed}.tum")).unwrap();
            }
            let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            let n = json["observability"]["unobservable"]
                .as_array()
                .unwrap()
                .len();
            assert!(
                n >= 4,
                "seed {seed}, interval {interval}: only {n} directions flagged: {}",
                json["observability"]
            );
            // Constant velocity: shifting b's clock changes none of its motions.
            let labels: Vec<&str> = json["observability"]["unobservable"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d["label"].as_str().unwrap())
                .collect();
            assert!(
                labels.contains(&"time offset"),
                "seed {seed}, interval {interval}: {labels:?}"
            );
        }
    }
    assert!(
        solved >= 3,
        "the case exercises the solve ({solved} of 6 runs solved)"
    );
}
