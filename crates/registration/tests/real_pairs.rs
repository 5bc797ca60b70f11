//! Registration on real scans: the small_gicp pair against its reference, from identity and
//! from perturbed starts; and the BALM pairs (3-30 deg apart) from identity.

use lidarcal_core::{se3, Mat3, Pose, Vec3, Vec6};
use lidarcal_io::pointcloud::read_scan;
use lidarcal_registration::multiscale::{register_multiscale, Stage};
use lidarcal_registration::voxel::voxel_downsample_centroid as voxel_downsample;
use lidarcal_registration::{register, Factor, Kernel, PreparedCloud, RegistrationParams};
use nalgebra::{Rotation3, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use std::path::PathBuf;

/// The real data folder (see `lidarcal_testdata`: skipped with a line when absent, a
/// failure when present but incomplete).
fn data() -> Option<PathBuf> {
    lidarcal_testdata::dataset(".")
}

fn prepared(path: &std::path::Path, voxel: f64) -> PreparedCloud {
    let (cloud, _) = read_scan(path).unwrap();
    PreparedCloud::new(voxel_downsample(&cloud.points, voxel), 10)
}

fn matrix_pose(m: &[f64]) -> Pose {
    let r = Mat3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    Pose::from_parts(Translation3::new(m[3], m[7], m[11]), q)
}

fn err(a: &Pose, b: &Pose) -> (f64, f64) {
    let e = a.inverse() * b;
    (
        (e.translation.vector).norm(),
        e.rotation.angle().to_degrees(),
    )
}

#[test]
fn small_gicp_pair_matches_its_reference_from_identity_and_perturbed_starts() {
    let Some(d) = data() else { return };
    let dir = d.join("small_gicp");
    let text = std::fs::read_to_string(dir.join("T_target_source.txt")).unwrap();
    let m: Vec<f64> = text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let reference = matrix_pose(&m);
    let target = prepared(&dir.join("target.ply"), 0.1);
    let source = prepared(&dir.join("source.ply"), 0.1);
    let params = RegistrationParams {
        factor: Factor::Gicp,
        max_correspondence_m: 1.0,
        ..Default::default()
    };
    let r = register(&target, &source, &Pose::identity(), &params).unwrap();
    let (et, er) = err(&reference, &r.target_from_source);
    eprintln!(
        "from identity: {:.2} mm, {:.4} deg, {} iterations, {} inliers",
        et * 1e3,
        er,
        r.iterations,
        r.inliers
    );
    assert!(et < 0.01 && er < 0.05 && r.converged);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for k in 0..10 {
        let dir3 = |rng: &mut rand_chacha::ChaCha8Rng| {
            Vec3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            )
            .normalize()
        };
        // Magnitudes up to the limits of 0.5 m and 10 deg, the last start at both.
        let scale = (k + 1) as f64 / 10.0;
        let dt = dir3(&mut rng) * 0.5 * scale;
        let dr = dir3(&mut rng) * 10f64.to_radians() * scale;
        let start = reference * se3::exp(&Vec6::new(dt.x, dt.y, dt.z, dr.x, dr.y, dr.z));
        let coarse = RegistrationParams {
            max_correspondence_m: 2.0,
            kernel: Kernel::Huber(0.5),
            ..params.clone()
        };
        let r0 = register(&target, &source, &start, &coarse).unwrap();
        let r = register(&target, &source, &r0.target_from_source, &params).unwrap();
        let (et, er) = err(&reference, &r.target_from_source);
        eprintln!(
            "start {k} ({:.2} m, {:.1} deg): {:.2} mm, {:.4} deg",
            dt.norm(),
            dr.norm().to_degrees(),
            et * 1e3,
            er
        );
        assert!(et < 0.01 && er < 0.05, "start {k}");
    }
}

#[test]
fn parallel_reduction_equals_serial() {
    let Some(d) = data() else { return };
    let dir = d.join("small_gicp");
    let target = prepared(&dir.join("target.ply"), 0.5);
    let source = prepared(&dir.join("source.ply"), 0.5);
    let t = se3::exp(&Vec6::new(0.4, 0.1, 0.0, 0.0, 0.0, 0.02));
    for factor in [Factor::PointToPoint, Factor::PointToPlane, Factor::Gicp] {
        let p = RegistrationParams {
            factor,
            ..Default::default()
        };
        let a = lidarcal_registration::register::linearize(
            &target,
            &source,
            &t,
            &RegistrationParams {
                parallel: false,
                ..p.clone()
            },
        );
        let b = lidarcal_registration::register::linearize(
            &target,
            &source,
            &t,
            &RegistrationParams {
                parallel: true,
                ..p
            },
        );
        assert_eq!(a.count, b.count);
        assert!(
            (a.h - b.h).norm() <= 1e-9 * a.h.norm()
                && (a.g - b.g).norm() <= 1e-9 * a.g.norm().max(1e-12)
        );
    }
}

fn balm_poses(path: &std::path::Path) -> Vec<Pose> {
    let text = std::fs::read_to_string(path).unwrap();
    let v: Vec<f64> = text
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    v.chunks_exact(16).map(matrix_pose).collect()
}

#[test]
fn balm_pairs_from_identity() {
    let Some(d) = data() else { return };
    let dir = d.join("balm_realworld");
    let poses = balm_poses(&dir.join("alidarPose.csv"));
    let scans: Vec<Vec<Vec3>> = (20..40)
        .map(|k| {
            read_scan(&dir.join(format!("bin_xyzi/full{k}.bin")))
                .unwrap()
                .0
                .points
        })
        .collect();
    let stages = Stage::wide_basin();
    let mut good = 0;
    for k in 0..19 {
        let expected = poses[20 + k].inverse() * poses[21 + k];
        let r = register_multiscale(&scans[k], &scans[k + 1], &Pose::identity(), &stages).unwrap();
        let (et, er) = err(&expected, &r.target_from_source);
        let ok = et < 0.02 && er < 0.5;
        good += usize::from(ok);
        eprintln!(
            "pair {}-{}: motion {:.2} m {:.1} deg; error {:.1} mm {:.3} deg {}",
            20 + k,
            21 + k,
            expected.translation.vector.norm(),
            expected.rotation.angle().to_degrees(),
            et * 1e3,
            er,
            if ok { "" } else { "<- off" }
        );
    }
    assert!(good >= 18, "{good} of 19 pairs within 2 cm / 0.5 deg");
}
