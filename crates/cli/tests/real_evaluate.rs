//! `lidarcal evaluate` on real parked rigs nobody here recorded.
//!
//! * PJLab's car (`pjlab_sensorscalib`, three scenes, a Pandar64 and two PandarQT): the rough
//!   guess PJLab ships with the data is scored worse than PJLab's own calibration and than
//!   lidarcal's `snapshot` on every metric, and `evaluate` says which of the last two is more
//!   consistent, with a confidence.
//! * hku-mars' mlcc (Livox MID-100 captures at two stops): mlcc's adjusted extrinsic beats a
//!   0.5 degree perturbation of itself.

mod common;

use common::{lidarcal, s, text};
use lidarcal_core::{se3, Pose, Vec3};
use lidarcal_io::pointcloud::read_scan;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use std::path::Path;

const METRICS: [&str; 5] = [
    "point_to_plane_rms_m",
    "free_space_conflict_share",
    "coral_nats",
    "entropy_nats",
    "plane_variance_m2",
];

fn pose_json(parent: &str, child: &str, p: &Pose) -> serde_json::Value {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    serde_json::json!({"parent_frame": parent, "child_frame": child,
        "translation_m": [t.x, t.y, t.z], "rotation_xyzw": [q.x, q.y, q.z, q.w]})
}

fn scan_starting(dir: &Path, prefix: &str) -> lidarcal_core::PointCloud {
    let path = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".pcd"))
        })
        .unwrap();
    read_scan(&path).unwrap().0
}

/// PJLab's calibration of left and right in top: each scene's from its merge (the scans
/// concatenated, left and right moved by PJLab's result: a rigid copy, recovered by Kabsch),
/// the three scenes' SE(3) mean.
fn pjlab_calibration(root: &Path) -> [Pose; 2] {
    let scenes = [
        ("0001", "2022-02-15-17-31-37-050"),
        ("0002", "2022-02-15-17-36-04-449"),
        ("0003", "2022-02-15-17-45-07-750"),
    ];
    let mut each: [Vec<Pose>; 2] = [Vec::new(), Vec::new()];
    for (folder, merge) in scenes {
        let dir = root.join("auto_calib/data").join(folder);
        let top = scan_starting(&dir, "top");
        let merged = read_scan(
            &root
                .join("old_4a948f6/test_samples/results")
                .join(format!("{merge}.pcd")),
        )
        .unwrap()
        .0;
        let mut start = top.len();
        for (k, name) in ["left", "right"].into_iter().enumerate() {
            let cloud = scan_starting(&dir, name);
            let theirs = &merged.points[start..start + cloud.len()];
            let (p, q): (Vec<Vec3>, Vec<Vec3>) = cloud
                .points
                .iter()
                .zip(theirs)
                .filter(|(a, b)| a.iter().chain(b.iter()).all(|v| v.is_finite()))
                .map(|(a, b)| (*a, *b))
                .unzip();
            each[k].push(se3::align(&p, &q).unwrap());
            start += cloud.len();
        }
    }
    [
        se3::average(&each[0]).unwrap(),
        se3::average(&each[1]).unwrap(),
    ]
}

/// PJLab's rough guess (`initial_extrinsic.txt`: roll pitch yaw [deg], x y z [m]).
fn rough_guess(path: &Path, device: usize) -> Pose {
    let text = std::fs::read_to_string(path).unwrap();
    let line = text
        .lines()
        .skip_while(|l| l.trim() != format!("device_id: {device}"))
        .nth(1)
        .unwrap();
    let v: Vec<f64> = line
        .split(':')
        .nth(1)
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    Pose::from_parts(
        Translation3::new(v[3], v[4], v[5]),
        UnitQuaternion::from_euler_angles(v[0].to_radians(), v[1].to_radians(), v[2].to_radians()),
    )
}

fn evaluation(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("evaluation.json")).unwrap()).unwrap()
}

#[test]
fn pjlab_the_rough_guess_scores_worse_than_both_calibrations_on_every_metric() {
    let Some(root) = lidarcal_testdata::dataset("pjlab_sensorscalib") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let data = root.join("auto_calib/data");
    let snap = dir.path().join("snap");
    let (a, b, c) = (data.join("0001"), data.join("0002"), data.join("0003"));
    let o = lidarcal(&[
        "snapshot",
        "--scene",
        s(&a),
        "--scene",
        s(&b),
        "--scene",
        s(&c),
        "--reference",
        "top",
        "--out",
        s(&snap),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let pj = pjlab_calibration(&root);
    let guess = data.join("0001/initial_extrinsic.txt");
    let write = |name: &str, poses: [Pose; 2]| {
        let path = dir.path().join(name);
        let v = serde_json::json!([
            pose_json("top", "left", &poses[0]),
            pose_json("top", "right", &poses[1])
        ]);
        std::fs::write(&path, v.to_string()).unwrap();
        path
    };
    let pj_file = write("pjlab.json", pj);
    let rough_file = write(
        "rough.json",
        [rough_guess(&guess, 1), rough_guess(&guess, 2)],
    );
    let out = dir.path().join("eval");
    let (pj_arg, rough_arg) = (
        format!("pjlab={}", s(&pj_file)),
        format!("rough={}", s(&rough_file)),
    );
    let o = lidarcal(&[
        "evaluate",
        "--run",
        s(&snap),
        "--candidate",
        &pj_arg,
        "--candidate",
        &rough_arg,
        "--out",
        s(&out),
        "--quiet",
    ]);
    let printed = text(&o);
    assert!(o.status.success(), "{printed}");
    eprintln!("{printed}");
    let e = evaluation(&out);
    for lidar in ["left", "right"] {
        let l = &e["lidars"][lidar]["candidates"];
        for m in METRICS {
            let v = |c: &str| l[c]["metrics"][m]["value"].as_f64();
            let rough = v("rough").unwrap_or(f64::INFINITY);
            let (fin, pjv) = (v("final").unwrap(), v("pjlab").unwrap());
            assert!(
                rough > fin && rough > pjv,
                "{lidar} {m}: rough {rough}, final {fin}, pjlab {pjv}"
            );
        }
        let words = e["lidars"][lidar]["verdicts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect::<Vec<_>>();
        let pj_words = words
            .iter()
            .find(|w| w.starts_with("pjlab is "))
            .expect("a verdict on pjlab");
        assert!(pj_words.contains("confidence"), "{pj_words}");
    }
}

/// mlcc's `tx ty tz qw qx qy qz` lines.
fn mlcc_poses(path: &Path) -> Vec<Pose> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            Pose::from_parts(
                Translation3::new(v[0], v[1], v[2]),
                UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[4], v[5], v[6])),
            )
        })
        .collect()
}

#[test]
fn mlcc_its_adjusted_extrinsic_beats_half_a_degree_off_it() {
    let Some(root) = lidarcal_testdata::dataset("mlcc") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let scene = root.join("scene2");
    let (platform, sub) = (
        mlcc_poses(&scene.join("pose.json")),
        mlcc_poses(&scene.join("ref.json")),
    );
    // The middle sub-lidar at stop 10 as the reference, the right one at stop 12.
    let mid_from_right = (platform[10] * sub[1]).inverse() * platform[12] * sub[2];
    let (m, r) = (scene.join("1/10.pcd"), scene.join("2/12.pcd"));
    let snap = dir.path().join("snap");
    let (ma, ra) = (format!("mid={}", s(&m)), format!("right={}", s(&r)));
    let o = lidarcal(&[
        "snapshot",
        "--lidar",
        &ma,
        "--lidar",
        &ra,
        "--out",
        s(&snap),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let off = mid_from_right
        * Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_euler_angles(0.0, 0.5f64.to_radians(), 0.0),
        );
    let file = |name: &str, p: &Pose| {
        let path = dir.path().join(name);
        std::fs::write(&path, pose_json("mid", "right", p).to_string()).unwrap();
        path
    };
    let (rf, of) = (file("ref.json", &mid_from_right), file("off.json", &off));
    let out = dir.path().join("eval");
    let (ra, oa) = (format!("mlcc={}", s(&rf)), format!("off={}", s(&of)));
    let o = lidarcal(&[
        "evaluate",
        "--run",
        s(&snap),
        "--candidate",
        &ra,
        "--candidate",
        &oa,
        "--out",
        s(&out),
        "--quiet",
    ]);
    let printed = text(&o);
    assert!(o.status.success(), "{printed}");
    eprintln!("{printed}");
    let e = evaluation(&out);
    let l = &e["lidars"]["right"]["candidates"];
    let v = |c: &str, m: &str| l[c]["metrics"][m]["value"].as_f64().unwrap();
    for m in [
        "point_to_plane_rms_m",
        "coral_nats",
        "entropy_nats",
        "plane_variance_m2",
    ] {
        assert!(
            v("off", m) > v("mlcc", m),
            "{m}: off {} against mlcc {}",
            v("off", m),
            v("mlcc", m)
        );
    }
}
