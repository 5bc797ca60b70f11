//! The readers on good, bad and real files: every problem is an error naming the file and line,
//! or a counted warning; never a panic.

use lidarcal_io::covariance::{
    parse_covariances, read_covariances, write_covariances, StampedCovariance,
};
use lidarcal_io::result_json::read_result;
use lidarcal_io::{parse_trajectory, read_trajectory, write_tum, IoError, TrajectoryFormat};
use std::path::{Path, PathBuf};

const TUM: &str = "# timestamp tx ty tz qx qy qz qw\n\
1.0 0 0 0 0 0 0 1\n\
1.1 0.1 0 0 0 0 0.0499792 0.9987503\n\
1.2 0.2 0 0 0 0 0.0998334 0.9950042\n";

fn parse(
    text: &str,
    format: Option<TrajectoryFormat>,
) -> Result<(lidarcal_core::Trajectory, lidarcal_io::TrajectoryReport), IoError> {
    parse_trajectory(Path::new("test.tum"), text, format, None)
}

#[test]
fn tum_with_spaces_or_commas_and_comments() {
    let (t, r) = parse(TUM, None).unwrap();
    assert_eq!(t.len(), 3);
    assert!(!r.was_unsorted && r.duplicates_dropped == 0 && r.non_finite_lines.is_empty());
    let commas = TUM.replace(' ', ", ").replace("#, ", "# ");
    let (t2, _) = parse(&commas, Some(TrajectoryFormat::Tum)).unwrap();
    assert_eq!(t, t2);
}

#[test]
fn malformed_line_names_file_line_and_expectation() {
    let bad = format!("{TUM}1.3 0.3 0 0 0 0 1\n");
    let e = parse(&bad, Some(TrajectoryFormat::Tum))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("test.tum:5") && e.contains("7 fields, expected 8"),
        "{e}"
    );
    let bad = format!("{TUM}1.3 0.3 zero 0 0 0 0 1\n");
    let e = parse(&bad, None).unwrap_err().to_string();
    assert!(
        e.contains("test.tum:5") && e.contains("'zero' is not a number"),
        "{e}"
    );
}

#[test]
fn nan_lines_are_skipped_and_counted() {
    let bad = format!("{TUM}1.3 nan 0 0 0 0 0 1\n1.4 0 inf 0 0 0 0 1\n");
    let (t, r) = parse(&bad, None).unwrap();
    assert_eq!(t.len(), 3);
    assert_eq!(r.non_finite_lines, vec![5, 6]);
    assert!(r
        .warnings(Path::new("x"))
        .iter()
        .any(|w| w.contains("2 lines with NaN, infinite or absurd values")));
}

#[test]
fn quaternion_far_from_unit_is_an_error() {
    let bad = format!("{TUM}1.3 0 0 0 0 0 0 2\n");
    let e = parse(&bad, None).unwrap_err().to_string();
    assert!(
        e.contains("test.tum:5") && e.contains("quaternion norm 2.000000"),
        "{e}"
    );
    // Slightly off: normalised and counted.
    let (_, r) = parse(&format!("{TUM}1.3 0 0 0 0 0 0 1.001\n"), None).unwrap();
    assert_eq!(r.normalised_quaternions, 1);
}

#[test]
fn unsorted_and_duplicate_stamps_are_fixed_and_reported() {
    let text = "2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n1.0 5 0 0 0 0 0 1\n3.0 0 0 0 0 0 0 1\n";
    let (t, r) = parse(text, None).unwrap();
    assert!(r.was_unsorted);
    assert_eq!(r.duplicates_dropped, 1);
    assert_eq!(
        t.poses.iter().map(|p| p.t_s).collect::<Vec<_>>(),
        vec![1.0, 2.0, 3.0]
    );
    assert_eq!(
        t.poses[0].world_from_sensor.translation.vector.x, 0.0,
        "the first of the duplicates is kept"
    );
}

#[test]
fn empty_and_comment_only_files_are_errors() {
    assert!(parse("", None)
        .unwrap_err()
        .to_string()
        .contains("no data lines"));
    assert!(parse("# nothing\n\n", Some(TrajectoryFormat::Tum))
        .unwrap_err()
        .to_string()
        .contains("no data lines"));
    assert!(parse("1 nan 0 0 0 0 0 1\n", None)
        .unwrap_err()
        .to_string()
        .contains("no usable poses"));
}

#[test]
fn missing_file_names_the_path() {
    let e = read_trajectory(Path::new("/nonexistent/a.tum"), None, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent/a.tum") && e.contains("cannot read"),
        "{e}"
    );
}

#[test]
fn kitti_euroc_and_ethz_layouts() {
    let kitti = "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n";
    let (t, r) = parse_trajectory(Path::new("p.txt"), kitti, None, None).unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::Kitti));
    assert!(r.synthetic_times);
    assert_eq!(t.poses[1].t_s, 0.1);
    assert_eq!(t.poses[1].world_from_sensor.translation.vector.x, 1.0);
    let times = [0.0, 0.5];
    let (t, _) = parse_trajectory(
        Path::new("p.txt"),
        kitti,
        None,
        Some((Path::new("times.txt"), &times)),
    )
    .unwrap();
    assert_eq!(t.poses[1].t_s, 0.5);
    let e = parse_trajectory(
        Path::new("p.txt"),
        kitti,
        None,
        Some((Path::new("times.txt"), &times[..1])),
    )
    .unwrap_err();
    assert!(e.to_string().contains("1 times for 2 poses"), "{e}");
    let skew = "1 0 0 0 0 2 0 0 0 0 1 0\n";
    assert!(parse_trajectory(Path::new("p.txt"), skew, None, None)
        .unwrap_err()
        .to_string()
        .contains("not orthonormal"));
    let euroc = "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n\
1403715524907143168,0.5,1.9,0.9,1,0,0,0,0.1\n1403715524912143104,0.6,1.9,0.9,1,0,0,0,0.1\n";
    let (t, r) = parse_trajectory(Path::new("gt.csv"), euroc, None, None).unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::Euroc));
    assert!((t.poses[1].t_s - t.poses[0].t_s - 0.005).abs() < 1e-6);
    let ethz = "1491560205.46, 1.1, -0.4, -0.1, -0.0459584753101, -0.00716696625751, 0.996374475301, -0.0712345289191\n";
    let (t, r) = parse_trajectory(Path::new("x.csv"), ethz, None, None).unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::EthzCsv));
    assert!((t.poses[0].world_from_sensor.rotation.k - 0.996374475301).abs() < 1e-3);
}

#[test]
fn tum_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let (t, _) = parse(TUM, None).unwrap();
    let p = dir.path().join("t.tum");
    write_tum(&p, &t).unwrap();
    let (back, _) = read_trajectory(&p, None, None).unwrap();
    for (a, b) in t.poses.iter().zip(&back.poses) {
        assert!((a.t_s - b.t_s).abs() < 1e-9);
        assert!(
            a.world_from_sensor
                .rotation
                .angle_to(&b.world_from_sensor.rotation)
                < 1e-9
        );
    }
}

fn cov_line(t: f64, diag: f64) -> String {
    let mut s = format!("{t}");
    for i in 0..6 {
        for j in 0..6 {
            s.push_str(if i == j { " " } else { " 0" });
            if i == j {
                s.push_str(&diag.to_string());
            }
        }
    }
    s + "\n"
}

#[test]
fn covariance_files_good_and_bad() {
    let p = Path::new("a.cov");
    let good = format!("# header\n{}{}", cov_line(1.1, 1e-4), cov_line(1.2, 2e-4));
    let rows = parse_covariances(p, &good).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1].covariance[(5, 5)], 2e-4);
    let short = "1.1 1 2 3\n";
    let e = parse_covariances(p, short).unwrap_err().to_string();
    assert!(e.contains("a.cov:1") && e.contains("expected 37"), "{e}");
    let mut fields = vec!["1.1".to_string()];
    fields.extend((0..36).map(|k| {
        if k % 7 == 0 {
            "1".to_string()
        } else if k == 1 {
            "0.5".to_string()
        } else {
            "0".to_string()
        }
    }));
    let asym = fields.join(" ");
    assert!(parse_covariances(p, &asym)
        .unwrap_err()
        .to_string()
        .contains("not symmetric"));
    let nan = cov_line(1.1, f64::NAN);
    assert!(parse_covariances(p, &nan)
        .unwrap_err()
        .to_string()
        .contains("NaN"));
    let neg = cov_line(1.1, -1.0);
    assert!(parse_covariances(p, &neg)
        .unwrap_err()
        .to_string()
        .contains("negative variance"));
    assert!(parse_covariances(p, "# only a comment\n")
        .unwrap_err()
        .to_string()
        .contains("no covariance rows"));
    // Round trip.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("c.cov");
    write_covariances(
        &f,
        &[StampedCovariance {
            t_s: 3.0,
            covariance: rows[0].covariance,
        }],
    )
    .unwrap();
    assert_eq!(
        read_covariances(&f).unwrap()[0].covariance,
        rows[0].covariance
    );
}

#[test]
fn bad_result_json_is_an_error_with_line() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("r.json");
    std::fs::write(&f, "{\n \"parent_frame\": 3\n}").unwrap();
    let e = read_result(&f).unwrap_err().to_string();
    assert!(e.contains("r.json:2"), "{e}");
}

/// The real data folder (see `lidarcal_testdata`: skipped with a line when absent, a
/// failure when present but incomplete).
fn data() -> Option<PathBuf> {
    lidarcal_testdata::dataset(".")
}

#[test]
fn real_files_of_every_format() {
    let Some(d) = data() else { return };
    let evo = d.join("evo_testdata");
    let (t, r) = read_trajectory(&evo.join("fr2_desk_groundtruth.txt"), None, None).unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::Tum));
    assert!(t.len() > 20_000);
    let (t, r) = read_trajectory(&evo.join("V102_groundtruth.csv"), None, None).unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::Euroc));
    assert_eq!(t.len(), 16_702);
    let (t, r) = read_trajectory(
        &evo.join("KITTI_00_gt.txt"),
        None,
        Some(&evo.join("KITTI_00_gt_times.txt")),
    )
    .unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::Kitti));
    assert_eq!(t.len(), 4541);
    let falcon = d.join("ethz_hand_eye/1_falcon/1_falcon_merged-2017-04-07-12-16-44_imu_odom.csv");
    let (t, r) = read_trajectory(&falcon, None, None).unwrap();
    assert_eq!(r.format, Some(TrajectoryFormat::EthzCsv));
    assert!(r.was_unsorted, "this real file has out-of-order stamps");
    assert_eq!(
        (t.len(), r.duplicates_dropped),
        (87, 11),
        "98 lines, 11 repeated stamps"
    );
}

#[test]
fn scans_bags_and_results_passed_as_trajectories_say_what_they_are() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes, expected) in [
        (
            "scan.pcd",
            b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\n".to_vec(),
            "PCD point cloud, a scan, not a trajectory",
        ),
        (
            "cloud.txt",
            b"ply\nformat ascii 1.0\n".to_vec(),
            "PLY point cloud",
        ),
        ("run.bag", b"#ROSBAG V2.0\n\x01\x02".to_vec(), "ROS1 bag"),
        ("run.mcap", b"\x89MCAP0\r\n".to_vec(), "MCAP"),
        ("run.db3", b"SQLite format 3\0".to_vec(), "ROS2 bag (.db3)"),
        (
            "result.json",
            b"{\n \"parent_frame\": \"a\"\n}".to_vec(),
            "result.json?",
        ),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = read_trajectory(&path, None, None).unwrap_err().to_string();
        assert!(e.contains(expected) && e.contains(name), "{name}: {e}");
    }
}

#[test]
fn a_prior_needs_only_a_translation_and_a_rotation() {
    use lidarcal_io::result_json::read_pose_prior;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("prior.json");
    std::fs::write(
        &p,
        r#"{"translation_m": [0.1, 0.2, 0.3], "rotation_xyzw": [0, 0, 0, 1]}"#,
    )
    .unwrap();
    let prior = read_pose_prior(&p).unwrap();
    assert_eq!(prior.parent_from_child.translation.vector.z, 0.3);
    assert!(prior.covariance.is_none());
    std::fs::write(&p, r#"{"translation_m": [0.1, 0.2, 0.3]}"#).unwrap();
    let e = read_pose_prior(&p).unwrap_err().to_string();
    assert!(
        e.contains("a prior needs at least") && e.contains("prior.json"),
        "{e}"
    );
    std::fs::write(
        &p,
        r#"{"translation_m": [0.1, 0.2, 0.3], "rotation_xyzw": [0, 0, 0, 3]}"#,
    )
    .unwrap();
    assert!(read_pose_prior(&p)
        .unwrap_err()
        .to_string()
        .contains("norm 3.0000"));
}
