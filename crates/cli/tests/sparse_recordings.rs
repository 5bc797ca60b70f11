//! Recordings at 2 Hz (the keyframes a SLAM system kept, scans saved every half second): the
//! association's tolerances and the pair spans follow the trajectories' own sample period, so
//! such recordings calibrate instead of being refused as "on different clocks".
//!
//! Real data: BALM's hand-held scans and keyframe poses (`../shared/data/balm_realworld`, one
//! scan every 0.5 s).

mod common;

use common::{data_dir, lidarcal, s, text};
use lidarcal_core::{se3, so3, CalibrationResult, Pose, Vec3, Vec6};
use nalgebra::{Matrix4, Translation3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::io::Write;
use std::path::Path;

/// BALM's keyframe poses and their stamps: 4x4 blocks, the stamp in the bottom-right element.
fn balm_poses(path: &Path) -> Vec<(f64, Pose)> {
    let numbers: Vec<f64> = std::fs::read_to_string(path)
        .unwrap()
        .split([',', '\n'])
        .filter_map(|v| v.trim().parse().ok())
        .collect();
    numbers
        .chunks_exact(16)
        .map(|m| {
            let t = m[15];
            let mut mat = Matrix4::from_row_slice(m);
            mat[(3, 3)] = 1.0;
            let rot = nalgebra::Rotation3::from_matrix(&mat.fixed_view::<3, 3>(0, 0).into());
            let pose = Pose::from_parts(
                Translation3::new(mat[(0, 3)], mat[(1, 3)], mat[(2, 3)]),
                nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
            );
            (t, pose)
        })
        .collect()
}

/// The secret extrinsic `a_from_b` of a case.
fn extrinsic(t: [f64; 3], r: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        so3::exp(&Vec3::new(r[0], r[1], r[2])),
    )
}

/// The result's error against `truth` in the result's own perturbation (x y z rx ry rz), each
/// component over its stated standard deviation; `None` for a component the result names as
/// not determined (its direction is checked by the observability tests, not here).
fn z_scores(r: &CalibrationResult, truth: &Pose) -> Vec<Option<f64>> {
    let est = r.parent_from_child().unwrap();
    let e: Vec6 = se3::log(&(est.inverse() * truth));
    let held: Vec<Vec6> = r
        .observability
        .unobservable
        .iter()
        .map(|d| Vec6::from_column_slice(&d.direction))
        .collect();
    (0..6)
        .map(|k| {
            let mut unit = Vec6::zeros();
            unit[k] = 1.0;
            let along_held = held.iter().any(|d| d.dot(&unit).abs() > 0.3);
            (!along_held).then(|| e[k] / r.covariance[k][k].sqrt())
        })
        .collect()
}

fn read_result(path: &Path) -> CalibrationResult {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Splits each of BALM's hand-held scans 20-39 (0.5 s apart; the first two parked) into two
/// lidars of 270 deg each, b's points in b's frame under a secret extrinsic, with the
/// keyframes' stamps: `calibrate` runs, and every determined component lies within 4 stated
/// sigma of the truth.
#[test]
fn two_lidars_cut_from_hand_held_scans_at_2_hz_calibrate() {
    let Some(data) = data_dir() else { return };
    let dir = data.join("balm_realworld");
    let poses = balm_poses(&dir.join("alidarPose.csv"));
    let tmp = tempfile::tempdir().unwrap();
    for (case, truth) in [
        ("turned", extrinsic([0.2, -0.1, 0.05], [0.1, -0.2, 0.6])),
        ("apart", extrinsic([-0.35, 0.25, -0.1], [-0.3, 0.15, -1.4])),
    ] {
        let b_from_a = truth.inverse();
        let (da, db) = (
            tmp.path().join(case).join("a"),
            tmp.path().join(case).join("b"),
        );
        std::fs::create_dir_all(&da).unwrap();
        std::fs::create_dir_all(&db).unwrap();
        let mut stamps = String::new();
        for (k, (stamp, _)) in poses.iter().enumerate().take(40).skip(20) {
            let bytes = std::fs::read(dir.join("bin_xyzi").join(format!("full{k}.bin"))).unwrap();
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for p in bytes.chunks_exact(16) {
                let f = |i: usize| f32::from_le_bytes(p[4 * i..4 * i + 4].try_into().unwrap());
                let (x, y, z, i) = (f(0), f(1), f(2), f(3));
                let azimuth = (y as f64).atan2(x as f64).to_degrees();
                if azimuth.abs() < 135.0 {
                    a.extend([x, y, z, i].iter().flat_map(|v| v.to_le_bytes()));
                }
                if azimuth.abs() > 45.0 {
                    let q = b_from_a * nalgebra::Point3::new(x as f64, y as f64, z as f64);
                    let c = [q.x as f32, q.y as f32, q.z as f32, i];
                    b.extend(c.iter().flat_map(|v| v.to_le_bytes()));
                }
            }
            std::fs::write(da.join(format!("{k:06}.bin")), a).unwrap();
            std::fs::write(db.join(format!("{k:06}.bin")), b).unwrap();
            stamps.push_str(&format!("{stamp:.6}\n"));
        }
        for d in [&da, &db] {
            std::fs::File::create(d.join("timestamps.txt"))
                .unwrap()
                .write_all(stamps.as_bytes())
                .unwrap();
        }
        let out = tmp.path().join(case).join("out");
        let o = lidarcal(&[
            "calibrate",
            "--lidar",
            &format!("a={}", s(&da)),
            "--lidar",
            &format!("b={}", s(&db)),
            "--out",
            s(&out),
        ]);
        let log = text(&o);
        assert!(o.status.success(), "{case}: {log}");
        assert!(!log.contains("different clocks"), "{case}: {log}");
        let r = read_result(&out.join("result.json"));
        let z = z_scores(&r, &truth);
        let (rot, trans) = common::pose_error(&r.parent_from_child().unwrap(), &truth);
        println!(
            "2 Hz hand-held, {case}: {:.3} deg, {:.1} mm from the truth, z {:?}, offset {:.2} ms",
            rot.to_degrees(),
            trans * 1e3,
            z.iter()
                .map(|v| v.map(|v| (v * 100.0).round() / 100.0))
                .collect::<Vec<_>>(),
            r.time_offset_s * 1e3
        );
        assert!(
            z.iter().flatten().all(|v| v.abs() < 4.0),
            "{case}: z {z:?}\n{log}"
        );
    }
}

/// Keyframe trajectories at 2 Hz (BALM's 177 poses, b's made from them under a secret
/// extrinsic, both the chains of their noisy motions), on one clock and with b's 0.2 s late
/// (between two keyframes): `handeye` pairs them, and the extrinsic and the offset are within 4
/// stated sigma.
#[test]
fn keyframe_trajectories_at_2_hz_are_paired_and_calibrated() {
    let Some(data) = data_dir() else { return };
    let poses = balm_poses(&data.join("balm_realworld").join("alidarPose.csv"));
    let truth = extrinsic([0.3, -0.1, 0.2], [0.2, -0.5, 1.0]);
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut noise = move || -> Pose {
        let mut draw = |std: f64| {
            let n: f64 = StandardNormal.sample(&mut rng);
            std * n
        };
        let rho = Vec3::new(draw(0.005), draw(0.005), draw(0.005));
        let r = 0.1_f64.to_radians();
        let phi = Vec3::new(draw(r), draw(r), draw(r));
        Pose::from_parts(Translation3::from(rho), so3::exp(&phi))
    };
    let mut write = |name: &str, of: &dyn Fn(&Pose) -> Pose, late_s: f64| {
        let path = tmp.path().join(name);
        let mut f = std::fs::File::create(&path).unwrap();
        let mut pose = of(&poses[0].1);
        for k in 0..poses.len() {
            if k > 0 {
                let step = of(&poses[k - 1].1).inverse() * of(&poses[k].1);
                pose = pose * step * noise();
            }
            let (t, q) = (pose.translation.vector, pose.rotation.coords);
            writeln!(
                f,
                "{:.6} {} {} {} {} {} {} {}",
                poses[k].0 + late_s,
                t.x,
                t.y,
                t.z,
                q.x,
                q.y,
                q.z,
                q.w
            )
            .unwrap();
        }
        path
    };
    let a = write("a.tum", &|p| *p, 0.0);
    for late_s in [0.0, 0.2] {
        let b = write(&format!("b{late_s}.tum"), &|p| p * truth, late_s);
        let out = tmp.path().join(format!("result{late_s}.json"));
        let o = lidarcal(&["handeye", "--a", s(&a), "--b", s(&b), "--out", s(&out)]);
        let log = text(&o);
        assert!(o.status.success(), "{log}");
        let r = read_result(&out);
        let z = z_scores(&r, &truth);
        let z_offset = (r.time_offset_s - late_s) / r.time_offset_std_s;
        println!("2 Hz keyframes, b {late_s} s late: z {z:?}, offset z {z_offset:.2}\n{log}");
        assert!(
            z.iter().all(|v| v.is_some_and(|v| v.abs() < 4.0)),
            "{z:?}\n{log}"
        );
        assert!(z_offset.abs() < 4.0, "{z_offset}\n{log}");
    }
}
