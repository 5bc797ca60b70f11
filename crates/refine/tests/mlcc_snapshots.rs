//! [`search_snapshot`] on real Livox scans: hku-mars' mlcc captures (a Livox MID-100 on a
//! platform turned between static stops; 38 deg wide sub-lidars, a non-repeating pattern),
//! against mlcc's own bundle adjustment of the stops and the sub-lidars.
//!
//! Three of the captures are stored: the middle sub-lidar at stop 10 and the right one at
//! stops 12 and 13. The motion between two of them is `(pose[k] ref[i])^-1 pose[l] ref[j]`
//! from mlcc's `pose.json` (platform poses) and `ref.json` (sub-lidar extrinsics), both `tx ty
//! tz qw qx qy qz`. The platform turned 16-45 deg between them; no guess is given.

use lidarcal_core::{Pose, Vec3};
use lidarcal_io::pointcloud::read_scan;
use lidarcal_odometry::OdometryParams;
use lidarcal_refine::{search_snapshot, RefineParams};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use std::path::Path;

/// The poses of an mlcc file, one `tx ty tz qw qx qy qz` per line.
fn poses(path: &Path) -> Vec<Pose> {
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
fn livox_captures_register_without_a_guess_as_mlcc_adjusted_them() {
    let Some(root) = lidarcal_testdata::dataset("mlcc") else {
        return;
    };
    let scene = root.join("scene2");
    let platform = poses(&scene.join("pose.json"));
    let sub_lidar = poses(&scene.join("ref.json"));
    // (sub-lidar, stop, file).
    let captures = [
        (1, 10, "1/10.pcd"),
        (2, 12, "2/12.pcd"),
        (2, 13, "2/13.pcd"),
    ];
    let (odometry, params) = (OdometryParams::default(), RefineParams::default());
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        let (ia, ka, fa) = captures[a];
        let (ib, kb, fb) = captures[b];
        let reference = read_scan(&scene.join(fa)).unwrap().0;
        let other = read_scan(&scene.join(fb)).unwrap().0;
        let theirs = (platform[ka] * sub_lidar[ia]).inverse() * platform[kb] * sub_lidar[ib];
        let s = search_snapshot(&reference, &other, None, &odometry, &params)
            .unwrap_or_else(|| panic!("{fb} did not register into {fa}"));
        let d = theirs.inverse() * s.best.a_from_b;
        let (dt, dr) = (d.translation.vector.norm(), d.rotation.angle().to_degrees());
        let turn = theirs.rotation.angle().to_degrees();
        let moved: Vec3 = theirs.translation.vector;
        eprintln!(
            "{fb} into {fa} (turned {turn:.1} deg, moved {:.1} cm): {:.2} cm / {dr:.3} deg from mlcc's, {:.0}% matched",
            100.0 * moved.norm(),
            100.0 * dt,
            100.0 * s.best.matched_fraction()
        );
        // mlcc's own merge of these captures is 2.5 cm apart at the median (SOURCE.md).
        assert!(dt < 0.03 && dr < 0.3, "{fb} into {fa}: {dt} m / {dr} deg");
    }
}
