//! [`register_snapshot`] on real multi-lidar scenes: a car's Hesai Pandar64 (top) and two
//! PandarQT (left, right), three parked scenes of PJLab's OpenCalib (`pjlab_sensorscalib`),
//! against PJLab's own calibration of each scene.
//!
//! PJLab ships its calibrated merge of each scene: the three clouds concatenated, left and
//! right moved into the top lidar's frame. The same points in the same order, so a rigid fit
//! (Kabsch) recovers PJLab's `top_from_left` and `top_from_right` to micrometres. That is a
//! calibration, not a ground truth: PJLab's three scenes (one rig, minutes apart) disagree
//! with each other by centimetres. Its initial guesses are 45 deg off (a global registration
//! problem, outside a refinement's basin), so the registrations start from PJLab's result
//! moved by a few degrees and centimetres.

use lidarcal_core::{se3, PointCloud, Pose, Vec3, Vec6};
use lidarcal_io::pointcloud::read_scan;
use lidarcal_odometry::OdometryParams;
use lidarcal_refine::{register_snapshot, search_snapshot, RefineParams};
use nalgebra::{Translation3, UnitQuaternion};
use std::path::Path;

/// The scenes: the folder of the three scans, and the name of PJLab's merge.
const SCENES: [(&str, &str); 3] = [
    ("0001", "2022-02-15-17-31-37-050"),
    ("0002", "2022-02-15-17-36-04-449"),
    ("0003", "2022-02-15-17-45-07-750"),
];

fn scan(dir: &Path, prefix: &str) -> PointCloud {
    let path = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(prefix) && n.ends_with(".pcd"))
        })
        .unwrap_or_else(|| panic!("no {prefix}*.pcd in {}", dir.display()));
    read_scan(&path).unwrap().0
}

/// The rigid `q = T p` fitting corresponding points (Kabsch), and its largest residual [m].
fn rigid_fit(p: &[Vec3], q: &[Vec3]) -> (Pose, f64) {
    let pose = lidarcal_core::se3::align(p, q).expect("enough points");
    let worst = p
        .iter()
        .zip(q)
        .map(|(a, b)| ((pose * nalgebra::Point3::from(*a)).coords - b).norm())
        .fold(0.0, f64::max);
    (pose, worst)
}

/// PJLab's `top_from_left` and `top_from_right` of a scene, from its merge.
fn pjlab_calibration(
    merged: &PointCloud,
    top: usize,
    left: &PointCloud,
    right: &PointCloud,
) -> [Pose; 2] {
    let mut out = [Pose::identity(); 2];
    let mut start = top;
    for (k, cloud) in [left, right].into_iter().enumerate() {
        let theirs = &merged.points[start..start + cloud.len()];
        let (p, q): (Vec<Vec3>, Vec<Vec3>) = cloud
            .points
            .iter()
            .zip(theirs)
            .filter(|(a, b)| a.iter().chain(b.iter()).all(|v| v.is_finite()))
            .map(|(a, b)| (*a, *b))
            .unzip();
        let (pose, worst) = rigid_fit(&p, &q);
        assert!(worst < 1e-4, "PJLab's merge is not a rigid copy: {worst} m");
        out[k] = pose;
        start += cloud.len();
    }
    out
}

fn difference(a: &Pose, b: &Pose) -> (f64, f64) {
    let e = a.inverse() * b;
    (e.translation.vector.norm(), e.rotation.angle().to_degrees())
}

/// Each snapshot registers from two starts (PJLab's result moved by 3 deg / 5 cm two ways) to
/// the same basin, within centimetres of PJLab's; and the three scenes' estimates of the one
/// rig agree with each other about as well as PJLab's own do.
#[test]
fn snapshots_of_a_parked_car_agree_with_pjlab_and_with_each_other() {
    let Some(root) = lidarcal_testdata::dataset("pjlab_sensorscalib") else {
        return;
    };
    let odometry = OdometryParams::default();
    let params = RefineParams::default();
    let nudges = [
        se3::exp(&Vec6::new(0.03, -0.03, 0.03, 0.03, 0.02, -0.03)),
        se3::exp(&Vec6::new(-0.05, 0.02, -0.03, -0.02, 0.03, 0.04)),
    ];
    let mut ours: Vec<[Pose; 2]> = Vec::new();
    let mut theirs: Vec<[Pose; 2]> = Vec::new();
    for (folder, merge) in SCENES {
        let dir = root.join("auto_calib/data").join(folder);
        let (top, left, right) = (scan(&dir, "top"), scan(&dir, "left"), scan(&dir, "right"));
        let merged = read_scan(
            &root
                .join("old_4a948f6/test_samples/results")
                .join(format!("{merge}.pcd")),
        )
        .unwrap()
        .0;
        let pjlab = pjlab_calibration(&merged, top.len(), &left, &right);
        let mut scene = [Pose::identity(); 2];
        for (k, (name, other)) in [("left", &left), ("right", &right)].into_iter().enumerate() {
            let found: Vec<_> = nudges
                .iter()
                .map(|n| {
                    register_snapshot(&top, other, &(pjlab[k] * n), &odometry, &params)
                        .unwrap_or_else(|| panic!("scene {folder}: {name} did not register"))
                })
                .collect();
            let share = found[0].matched as f64 / found[0].points as f64;
            let (st, sr) = difference(&found[0].a_from_b, &found[1].a_from_b);
            let (dt, dr) = difference(&pjlab[k], &found[0].a_from_b);
            eprintln!(
                "scene {folder} {name}: {:.2} cm / {dr:.3} deg from PJLab's; {:.0}% of its points matched; the two starts {:.2} cm / {sr:.3} deg apart",
                dt * 100.0,
                share * 100.0,
                st * 100.0
            );
            assert!(share > 0.15, "scene {folder} {name}: {share}");
            // The same basin: within 2 cm (scene 0002's left lidar sees one direction weakly,
            // and its two starts end 1.0 cm apart along it) and 0.05 deg.
            assert!(
                st < 0.02 && sr < 0.05,
                "scene {folder} {name}: starts {st} m / {sr} deg apart"
            );
            assert!(
                dt < 0.05 && dr < 0.3,
                "scene {folder} {name}: {dt} m / {dr} deg from PJLab's"
            );
            scene[k] = found[0].a_from_b;
        }
        ours.push(scene);
        theirs.push(pjlab);
    }
    for (k, name) in ["left", "right"].into_iter().enumerate() {
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            let (dt, dr) = difference(&ours[i][k], &ours[j][k]);
            let (pt, pr) = difference(&theirs[i][k], &theirs[j][k]);
            eprintln!(
                "{name}, scenes {} and {}: ours {:.2} cm / {dr:.3} deg apart, PJLab's {:.2} cm / {pr:.3} deg",
                SCENES[i].0,
                SCENES[j].0,
                dt * 100.0,
                pt * 100.0
            );
            assert!(
                dt < 0.05 && dr < 0.35,
                "{name}, scenes {i}, {j}: {dt} m / {dr} deg apart"
            );
        }
    }
}

/// PJLab's deliberately perturbed initial guess of `device` (1: left, 2: right) in a scene's
/// `initial_extrinsic.txt` (`(Roll,Pitch,Yaw,tx,ty,tz): r p y x y z`, degrees and metres).
fn pjlab_guess(path: &Path, device: usize) -> Pose {
    let text = std::fs::read_to_string(path).unwrap();
    let line = text
        .lines()
        .skip_while(|l| l.trim() != format!("device_id: {device}"))
        .nth(1)
        .unwrap_or_else(|| panic!("no device {device} in {}", path.display()));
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

/// [`search_snapshot`] without a guess and from PJLab's perturbed guesses (52-90 deg and
/// 3-12 cm from PJLab's calibration): the basin a start at PJLab's calibration reaches, within
/// centimetres of PJLab's.
#[test]
fn the_search_finds_the_rig_without_a_guess() {
    let Some(root) = lidarcal_testdata::dataset("pjlab_sensorscalib") else {
        return;
    };
    let odometry = OdometryParams::default();
    let params = RefineParams::default();
    for (folder, merge) in SCENES {
        let dir = root.join("auto_calib/data").join(folder);
        let (top, left, right) = (scan(&dir, "top"), scan(&dir, "left"), scan(&dir, "right"));
        let merged = read_scan(
            &root
                .join("old_4a948f6/test_samples/results")
                .join(format!("{merge}.pcd")),
        )
        .unwrap()
        .0;
        let pjlab = pjlab_calibration(&merged, top.len(), &left, &right);
        let guesses = root
            .join("old_4a948f6/test_samples/real_world")
            .join(merge)
            .join("initial_extrinsic.txt");
        for (k, (name, other)) in [("left", &left), ("right", &right)].into_iter().enumerate() {
            let near = register_snapshot(&top, other, &pjlab[k], &odometry, &params).unwrap();
            let guess = pjlab_guess(&guesses, k + 1);
            let (gt, gr) = difference(&pjlab[k], &guess);
            for (how, g) in [("no guess", None), ("PJLab's guess", Some(&guess))] {
                let t0 = std::time::Instant::now();
                let s = search_snapshot(&top, other, g, &odometry, &params)
                    .unwrap_or_else(|| panic!("scene {folder} {name}: nothing registered"));
                let (dt, dr) = difference(&near.a_from_b, &s.best.a_from_b);
                let runner = s.runner_up.as_ref().map_or(0.0, |r| r.matched_fraction());
                eprintln!(
                    "scene {folder} {name}, {how} ({:.0} cm / {gr:.0} deg off): {:.2} cm / {dr:.3} deg from the near start's, {:.0}% matched (runner-up {:.0}%), {} starts, {:.1} s",
                    gt * 100.0,
                    dt * 100.0,
                    100.0 * s.best.matched_fraction(),
                    100.0 * runner,
                    s.starts,
                    t0.elapsed().as_secs_f64()
                );
                // The near start's basin (the fine match ends up to 1 cm apart along a weakly
                // seen direction, as from the nudged starts above), and no other pose nearly
                // as good.
                assert!(
                    dt < 0.02 && dr < 0.05,
                    "scene {folder} {name}, {how}: {dt} m / {dr} deg from the near start's"
                );
                assert!(
                    runner < 0.9 * s.best.matched_fraction(),
                    "scene {folder} {name}, {how}: ambiguous ({runner})"
                );
                let (pt, pr) = difference(&pjlab[k], &s.best.a_from_b);
                assert!(
                    pt < 0.05 && pr < 0.3,
                    "scene {folder} {name}, {how}: {pt} m / {pr} deg from PJLab's"
                );
            }
        }
    }
}
