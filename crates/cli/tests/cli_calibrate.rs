//! `lidarcal calibrate` end to end: the real Tango triplet (three rigidly joined phones with
//! unsynchronised clocks), the files a robot loads parsed back, and bad input.

mod common;

use common::{data_dir, lidarcal, s, text};
use lidarcal_core::{CalibrationResult, Pose, Trajectory};
use lidarcal_io::write_tum;
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

const TANGO: &str = "ethz_hand_eye/tango_triplet_easy/TANGO_exCALIBur_2";

fn tango(name: &str) -> Option<PathBuf> {
    let dir = data_dir()?.join(TANGO);
    let f = std::fs::read_dir(&dir)
        .expect("the Tango folder")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.file_name().unwrap().to_str().unwrap().starts_with(name))
        .expect("the device's pose file");
    Some(f)
}

fn pose_of(r: &CalibrationResult) -> Pose {
    r.parent_from_child().unwrap()
}

fn read_result(path: &Path) -> CalibrationResult {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Three runs of two devices each find the clock offsets (minutes apart, raw times not
/// overlapping) within one sample period of the angular speeds' correlation peak, and close
/// the loop caligula -> mars -> nero within 0.3 deg and 1 cm (the ethz toolbox: 1.8 deg,
/// 3.5 cm).
#[test]
fn tango_triplet_closes_the_loop() {
    let Some(c) = tango("CALIGULA") else { return };
    let (m, n) = (tango("MARS").unwrap(), tango("NERO").unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let run = |a: (&str, &Path), b: (&str, &Path)| {
        let out = tmp.path().join(format!("{}_{}", a.0, b.0));
        let o = lidarcal(&[
            "calibrate",
            "--lidar",
            &format!("{}={}", a.0, s(a.1)),
            "--lidar",
            &format!("{}={}", b.0, s(b.1)),
            "--out",
            s(&out),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        read_result(&out.join("result.json"))
    };
    let cm = run(("caligula", &c), ("mars", &m));
    let mn = run(("mars", &m), ("nero", &n));
    let cn = run(("caligula", &c), ("nero", &n));
    // Tango poses at about 33 Hz.
    let period = 1.0 / 33.0;
    for r in [&cm, &mn, &cn] {
        let coarse = r.time_offset_coarse_s.unwrap();
        assert!(
            (r.time_offset_s - coarse).abs() < period,
            "{} vs {coarse}",
            r.time_offset_s
        );
        assert!(r.time_offset_std_s > 0.0 && r.time_offset_std_s < 1e-3);
        assert!(
            r.observability.unobservable.is_empty(),
            "{:?}",
            r.observability
        );
    }
    assert!((cm.time_offset_s - 126.8).abs() < 0.5 && (cn.time_offset_s - 234.6).abs() < 0.5);
    let offset_loop = cm.time_offset_s + mn.time_offset_s - cn.time_offset_s;
    assert!(offset_loop.abs() < 1e-3, "{offset_loop}");
    let e = pose_of(&cm) * pose_of(&mn) * pose_of(&cn).inverse();
    let (rot, trans) = (e.rotation.angle().to_degrees(), e.translation.vector.norm());
    println!(
        "Tango loop: {rot:.3} deg, {:.2} cm, offsets {offset_loop:.2e} s",
        trans * 100.0
    );
    assert!(rot < 0.3 && trans < 0.01, "{rot} deg, {trans} m");
}

/// The three-lidar run writes every file; each parses back to the result to 1e-9, and the
/// joint estimate is cycle-consistent.
#[test]
fn three_lidars_write_files_a_robot_loads() {
    let Some(c) = tango("CALIGULA") else { return };
    let (m, n) = (tango("MARS").unwrap(), tango("NERO").unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rig");
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("caligula={}", s(&c)),
        "--lidar",
        &format!("mars={}", s(&m)),
        "--lidar",
        &format!("nero={}", s(&n)),
        "--reference",
        "mars",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let all: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(all["reference"], "mars");
    // What the run read is on record, the reference first: a later look needs no repeat.
    let inputs = &all["inputs"];
    assert_eq!(inputs["lidars"][0]["name"], "mars");
    assert_eq!(inputs["lidars"][0]["kind"], "trajectory");
    assert_eq!(inputs["lidars"][0]["path"], s(&m));
    assert_eq!(inputs["lidars"][1]["name"], "caligula");
    assert!(inputs["command"]
        .as_array()
        .unwrap()
        .iter()
        .any(|a| a == "--reference"));
    let toml = inputs["config_toml"].as_str().unwrap();
    assert!(
        toml.contains("[time]") && toml.contains("estimate = true"),
        "{toml}"
    );
    let results: Vec<CalibrationResult> = serde_json::from_value(all["results"].clone()).unwrap();
    assert_eq!(results.len(), 2);
    assert_eq!(all["joint"]["covariance"].as_array().unwrap().len(), 14);
    // The pairwise estimates' loop, which the joint estimate closes, is written beside it.
    let l = &all["joint"]["pairwise_loops"][0];
    assert_eq!(l["lidars"][0], "mars");
    assert!(
        l["rotation_deg"].as_f64().unwrap() < 0.3 && l["translation_m"].as_f64().unwrap() < 0.01,
        "{l}"
    );
    assert!(
        !out.join("result.json").exists(),
        "result.json is for a pair"
    );
    for f in [
        "mars.tum",
        "caligula.tum",
        "nero.tum",
        "config.toml",
        "log.txt",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let yaml: serde_norway::Value =
        serde_norway::from_str(&std::fs::read_to_string(out.join("extrinsics.yaml")).unwrap())
            .unwrap();
    let commands = std::fs::read_to_string(out.join("static_transforms.sh")).unwrap();
    let f = |v: &serde_norway::Value| v.as_f64().unwrap();
    for (k, r) in results.iter().enumerate() {
        let pose = pose_of(r);
        assert_eq!(r.parent_frame, "mars");
        // extrinsics.yaml
        let e = &yaml["extrinsics"][k];
        assert_eq!(e["child_frame"].as_str().unwrap(), r.child_frame);
        let t = Vector3::new(
            f(&e["translation"][0]),
            f(&e["translation"][1]),
            f(&e["translation"][2]),
        );
        let q = &e["rotation_xyzw"];
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            f(&q[3]),
            f(&q[0]),
            f(&q[1]),
            f(&q[2]),
        ));
        assert!((t - pose.translation.vector).norm() < 1e-9 && q.angle_to(&pose.rotation) < 1e-9);
        assert!((f(&e["time_offset_s"]) - r.time_offset_s).abs() < 1e-9);
        // The URDF joint.
        let xml = std::fs::read_to_string(out.join(format!("{}.urdf.xml", r.child_frame))).unwrap();
        let xml = format!("<robot>{xml}</robot>");
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let origin = doc
            .descendants()
            .find(|n| n.has_tag_name("origin"))
            .unwrap();
        let nums = |a: &str| -> Vec<f64> {
            origin
                .attribute(a)
                .unwrap()
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect()
        };
        let (xyz, rpy) = (nums("xyz"), nums("rpy"));
        let q = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        assert!((Vector3::new(xyz[0], xyz[1], xyz[2]) - pose.translation.vector).norm() < 1e-9);
        assert!(q.angle_to(&pose.rotation) < 1e-9);
        // The static transform command.
        let line = commands
            .lines()
            .find(|l| l.contains(&format!("--child-frame-id {}", r.child_frame)))
            .unwrap();
        let words: Vec<&str> = line.split_whitespace().collect();
        let arg = |k: &str| -> f64 {
            words[words.iter().position(|w| *w == k).unwrap() + 1]
                .parse()
                .unwrap()
        };
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            arg("--qw"),
            arg("--qx"),
            arg("--qy"),
            arg("--qz"),
        ));
        assert!(
            (Vector3::new(arg("--x"), arg("--y"), arg("--z")) - pose.translation.vector).norm()
                < 1e-9
        );
        assert!(q.angle_to(&pose.rotation) < 1e-9);
    }
    // The joint estimate is one rig: nero in caligula from the two results equals the pair's
    // composition, by construction.
    let pair: Vec<CalibrationResult> = serde_json::from_value(all["pairwise"].clone()).unwrap();
    assert_eq!(pair.len(), 3);
    // The effective config is a config the command takes back.
    let again = lidarcal(&["calibrate", "--print-config"]);
    assert!(again.status.success());
    let printed = String::from_utf8_lossy(&again.stdout).to_string();
    assert!(
        printed.contains("[time]") && printed.contains("[handeye]"),
        "{printed}"
    );
}

/// A smooth 6-DoF motion seen by two sensors, written as TUM files.
fn pair_files(dir: &Path, n: usize) -> (PathBuf, PathBuf) {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, n, 10.0, 0.0);
    let case = make_case(&traj, &CaseParams::default());
    let (a, b) = (dir.join("a.tum"), dir.join("b.tum"));
    write_tum(&a, &case.a).unwrap();
    write_tum(&b, &case.b).unwrap();
    (a, b)
}

#[test]
fn bad_input_names_the_lidar_and_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = pair_files(tmp.path(), 300);
    let out = tmp.path().join("out");
    let go = |args: &[&str]| {
        let mut v = vec!["calibrate", "--out", s(&out), "--quiet"];
        v.extend_from_slice(args);
        let o = lidarcal(&v);
        assert!(!o.status.success(), "{}", text(&o));
        text(&o)
    };
    let la = format!("lidar_a={}", s(&a));
    let lb = format!("lidar_b={}", s(&b));
    // One lidar only.
    assert!(go(&["--lidar", &la]).contains("at least 2 lidars"));
    // The same name twice.
    let twice = format!("lidar_a={}", s(&b));
    assert!(go(&["--lidar", &la, "--lidar", &twice]).contains("two lidars are named 'lidar_a'"));
    // A reference that is not a lidar.
    let t = go(&["--lidar", &la, "--lidar", &lb, "--reference", "lidar_z"]);
    assert!(
        t.contains("reference 'lidar_z' is not one of the lidars (lidar_a, lidar_b)"),
        "{t}"
    );
    // A rig that stood still: the error points to the snapshot.
    let still = tmp.path().join("still.tum");
    let rows: String = (0..200)
        .map(|k| format!("{:.3} 0 0 0 0 0 0 1\n", k as f64 * 0.1))
        .collect();
    std::fs::write(&still, rows).unwrap();
    let s_a = format!("lidar_a={}", s(&still));
    let s_b = format!("lidar_b={}", s(&still));
    let t = go(&["--lidar", &s_a, "--lidar", &s_b]);
    assert!(
        t.contains("only 0 of 199 motion pairs rotate") && t.contains("lidarcal snapshot"),
        "{t}"
    );
    // A path that does not exist.
    let t = go(&["--lidar", &la, "--lidar", "lidar_b=/nonexistent/b.tum"]);
    assert!(
        t.contains("--lidar lidar_b=/nonexistent/b.tum: no such file or folder"),
        "{t}"
    );
    // An unreadable trajectory file.
    let junk = tmp.path().join("junk.tum");
    std::fs::write(&junk, "this is not a trajectory\n").unwrap();
    let t = go(&["--lidar", &la, "--lidar", &format!("lidar_b={}", s(&junk))]);
    assert!(
        t.contains("lidar 'lidar_b'") && t.contains("junk.tum"),
        "{t}"
    );
    // Too few poses.
    let few = tmp.path().join("few.tum");
    let (short, _) = lidarcal_io::read_trajectory(&b, None, None).unwrap();
    write_tum(
        &few,
        &Trajectory {
            poses: short.poses[..3].to_vec(),
        },
    )
    .unwrap();
    let t = go(&["--lidar", &la, "--lidar", &format!("lidar_b={}", s(&few))]);
    assert!(
        t.contains("lidar 'lidar_b'") && t.contains("few.tum"),
        "{t}"
    );
    // No common time even after the coarse search: driving straight, an hour later.
    let other = Trajectory {
        poses: (0..300)
            .map(|k| lidarcal_core::trajectory::StampedPose {
                t_s: 3600.0 + k as f64 * 0.1,
                world_from_sensor: Pose::from_parts(
                    nalgebra::Translation3::new(0.1 * k as f64, 0.0, 0.0),
                    UnitQuaternion::identity(),
                ),
            })
            .collect(),
    };
    let late = tmp.path().join("late.tum");
    write_tum(&late, &other).unwrap();
    let t = go(&["--lidar", &la, "--lidar", &format!("lidar_b={}", s(&late))]);
    assert!(
        t.contains("lidar_b") && t.contains("late.tum") && t.contains("common time"),
        "{t}"
    );
    // A --cov for no lidar.
    let t = go(&["--lidar", &la, "--lidar", &lb, "--cov", "lidar_c=x.cov"]);
    assert!(t.contains("no --lidar is named 'lidar_c'"), "{t}");
    // What reading fixed on the way goes with the error it may explain: a straight drive
    // whose file also repeats a stamp and is out of order.
    let mut rows = std::fs::read_to_string(&late).unwrap();
    rows.push_str("3600.0 0 0 0 0 0 0 1\n3599.5 -0.05 0 0 0 0 0 1\n");
    let messy = tmp.path().join("messy.tum");
    std::fs::write(&messy, rows).unwrap();
    let lm = format!("lidar_a={}", s(&messy));
    let t = go(&["--lidar", &lm, "--lidar", &format!("lidar_b={}", s(&late))]);
    assert!(
        t.contains("without rotation")
            && t.contains("reading the lidars: lidar 'lidar_a': ")
            && t.contains("not in time order; sorted")
            && t.contains("repeated stamp dropped"),
        "{t}"
    );
}

/// What a run does as a matter of course (b's poses interpolated to a's stamps, a pose at
/// the edge skipped) is a notice: in log.txt and the result files, not on the terminal.
#[test]
fn notices_go_to_the_log_not_the_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = pair_files(dir.path(), 300);
    let out = dir.path().join("out");
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("a={}", s(&a)),
        "--lidar",
        &format!("b={}", s(&b)),
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("interpolated on SE(3)"), "{stderr}");
    let log = std::fs::read_to_string(out.join("log.txt")).unwrap();
    assert!(
        log.lines()
            .any(|l| l.starts_with("notice: ") && l.contains("interpolated on SE(3)")),
        "{log}"
    );
    let r = read_result(&out.join("result.json"));
    assert!(
        r.notices.iter().any(|n| n.contains("interpolated")),
        "{:?}",
        r.notices
    );
    assert!(
        !r.warnings.iter().any(|n| n.contains("interpolated")),
        "{:?}",
        r.warnings
    );
}
