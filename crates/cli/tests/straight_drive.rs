//! A short straight drive (the simulator's `straight` profile, 10 s along the tunnel): the
//! motion determines little (the clock offset's correlation has no distinct peak; the
//! translation along the travel is left to the noise), the lidars' overlap has to. The result
//! must not be a confident wrong number: every lidar's map refinement runs from a start and an
//! offset that do not rest on the motion's answer, and the truth lies inside the stated
//! covariance (7-D, the clock offset with it) or the part is named NOT determined.

mod common;

use common::{lidarcal, s, text};
use lidarcal_core::{se3, CalibrationResult, Pose, Vec6};
use nalgebra::{Translation3, UnitQuaternion};
use std::path::Path;

/// chi-square with 7 degrees of freedom at 99.73% (3 sigma).
const CHI2_7_3SIGMA: f64 = 21.85;

fn truth_of(dir: &Path) -> Vec<(String, Pose, f64)> {
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    t["lidars"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let e = &l["extrinsic"];
            let v = |k: &str, i: usize| e[k][i].as_f64().unwrap();
            let pose = Pose::from_parts(
                Translation3::new(
                    v("translation_m", 0),
                    v("translation_m", 1),
                    v("translation_m", 2),
                ),
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    v("rotation_xyzw", 3),
                    v("rotation_xyzw", 0),
                    v("rotation_xyzw", 1),
                    v("rotation_xyzw", 2),
                )),
            );
            (
                l["name"].as_str().unwrap().to_string(),
                pose,
                l["clock_offset_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_short_straight_drive_is_calibrated_from_the_overlap_or_says_what_it_cannot() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--profile",
        "straight",
        "--duration",
        "10",
        "--seed",
        "5",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("out");
    let (a, b, c) = (
        sim.join("lidar_a"),
        sim.join("lidar_b"),
        sim.join("lidar_c"),
    );
    let (a, b, c) = (
        format!("lidar_a={}", s(&a)),
        format!("lidar_b={}", s(&b)),
        format!("lidar_c={}", s(&c)),
    );
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &a,
        "--lidar",
        &b,
        "--lidar",
        &c,
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let printed = text(&o);
    assert!(printed.contains("determined by    "), "{printed}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let truth = truth_of(&sim);
    for r in results["results"].as_array().unwrap() {
        let r: CalibrationResult = serde_json::from_value(r.clone()).unwrap();
        let (_, t, offset) = truth.iter().find(|(n, _, _)| *n == r.child_frame).unwrap();
        let m = r.map_refinement.as_ref().expect("the map refinement ran");
        assert!(
            m.used * 2 >= m.keyframes,
            "{}: {} of {}",
            r.child_frame,
            m.used,
            m.keyframes
        );
        let est = r.parent_from_child().unwrap();
        let e: Vec6 = se3::log(&(t.inverse() * est));
        let x = nalgebra::SVector::<f64, 7>::from_fn(|i, _| {
            if i < 6 {
                e[i]
            } else {
                r.time_offset_s - offset
            }
        });
        let c = nalgebra::SMatrix::<f64, 7, 7>::from_fn(|i, j| r.covariance_with_time[i][j]);
        let nees = x.dot(&(c.try_inverse().unwrap() * x));
        eprintln!(
            "{}: rotation {:.3} deg, translation {:.1} mm, offset {:+.1} ms, NEES7 {nees:.1}, not determined {:?}",
            r.child_frame,
            e.fixed_rows::<3>(3).norm().to_degrees(),
            e.fixed_rows::<3>(0).norm() * 1e3,
            (r.time_offset_s - offset) * 1e3,
            r.observability.unobservable.iter().map(|u| &u.label).collect::<Vec<_>>()
        );
        assert!(nees < CHI2_7_3SIGMA, "{}: NEES7 {nees}", r.child_frame);
        // The rotation comes from the overlap, to a tenth of a degree.
        assert!(
            e.fixed_rows::<3>(3).norm().to_degrees() < 0.15,
            "{}",
            r.child_frame
        );
    }
}

/// Straight along the flat hall for 6 s: not a pair of poses turns by 0.1 deg, so the motion
/// determines nothing. `calibrate` leaves the extrinsic to the overlap instead of refusing:
/// lidar_b (which overlaps the reference) is found by the search over every orientation, 90 deg
/// from the start, and every part not reported NOT determined holds the truth within 3.5 of its
/// stated sigma (the translation along the travel is tied to the clock offset, which such a
/// drive cannot tell: both are named NOT determined). The downward lidar, whose own odometry
/// fails on the featureless floor, is found by the overlap alike: its keyframes are deskewed
/// with the reference's motion, not with its own odometry's.
#[test]
fn a_drive_without_rotation_is_left_to_the_overlap() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--profile",
        "straight",
        "--world",
        "hall",
        "--duration",
        "6",
        "--seed",
        "7",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.path().join("out");
    let lidar = |n: &str| format!("{n}={}", s(&sim.join(n)));
    let (a, b, c) = (lidar("lidar_a"), lidar("lidar_b"), lidar("lidar_c"));
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &a,
        "--lidar",
        &b,
        "--lidar",
        &c,
        "--out",
        s(&out),
    ]);
    let printed = text(&o);
    assert!(o.status.success(), "{printed}");
    assert!(
        printed.contains("the motion determines nothing"),
        "{printed}"
    );
    assert!(
        printed.contains("search over every orientation"),
        "{printed}"
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let truth = truth_of(&sim);
    for r in results["results"].as_array().unwrap() {
        let r: CalibrationResult = serde_json::from_value(r.clone()).unwrap();
        let (_, t, _) = truth.iter().find(|(n, _, _)| *n == r.child_frame).unwrap();
        let est = r.parent_from_child().unwrap();
        let rot = (t.rotation.inverse() * est.rotation).angle().to_degrees();
        let dt = est.translation.vector - t.translation.vector;
        let open = |i: usize| {
            r.observability
                .unobservable
                .iter()
                .any(|u| u.direction[i].abs() > 0.7)
        };
        eprintln!(
            "{}: rotation {rot:.3} deg, translation {:.1} {:.1} {:.1} mm, not determined {:?}",
            r.child_frame,
            dt.x * 1e3,
            dt.y * 1e3,
            dt.z * 1e3,
            r.observability
                .unobservable
                .iter()
                .map(|u| &u.label)
                .collect::<Vec<_>>()
        );
        assert!(r.map_refinement.is_some(), "{}", r.child_frame);
        assert!(rot < 0.1, "{}: {rot} deg", r.child_frame);
        for i in 0..3 {
            let sd = r.covariance_ros[i][i].sqrt();
            assert!(
                open(i) || dt[i].abs() < 3.5 * sd,
                "{} axis {i}: {} m at a stated {sd} m",
                r.child_frame,
                dt[i]
            );
        }
        assert!(
            open(0),
            "{}: the travel is tied to the offset",
            r.child_frame
        );
    }
}
