//! The start-up stage (`OdometryParams::startup_refine`) on the small_gicp pair: two real
//! frames, the first motion against a map of one sweep.

use lidarcal_core::{Mat3, PointCloud, Pose};
use lidarcal_io::pointcloud::read_scan;
use lidarcal_odometry::{Odometry, OdometryParams};
use nalgebra::{Rotation3, Translation3, UnitQuaternion};

fn reference(dir: &std::path::Path) -> Pose {
    let m: Vec<f64> = std::fs::read_to_string(dir.join("T_target_source.txt"))
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let r = Mat3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    Pose::from_parts(
        Translation3::new(m[3], m[7], m[11]),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r)),
    )
}

fn first_motion(params: OdometryParams, frames: &[PointCloud]) -> Pose {
    let mut odo = Odometry::new(params);
    odo.process(&frames[0]).unwrap();
    odo.process(&frames[1]).unwrap().motion
}

#[test]
fn the_first_motion_of_a_dense_pair_reaches_its_reference_with_the_startup_stage() {
    let Some(dir) = lidarcal_testdata::dataset("small_gicp") else {
        return;
    };
    let frames: Vec<PointCloud> = ["target.ply", "source.ply"]
        .iter()
        .map(|f| read_scan(&dir.join(f)).unwrap().0)
        .collect();
    let truth = reference(&dir);
    let err = |m: &Pose| {
        let e = truth.inverse() * m;
        (e.translation.vector.norm(), e.rotation.angle().to_degrees())
    };
    let (plain_m, plain_deg) = err(&first_motion(OdometryParams::default(), &frames));
    let (m, deg) = err(&first_motion(
        OdometryParams {
            startup_refine: true,
            ..Default::default()
        },
        &frames,
    ));
    eprintln!(
        "voxel map alone {:.2} cm / {plain_deg:.3} deg; with the start-up stage {:.2} cm / {deg:.3} deg",
        plain_m * 100.0,
        m * 100.0
    );
    assert!(m < 0.01 && deg < 0.05, "{m} m, {deg} deg");
}
