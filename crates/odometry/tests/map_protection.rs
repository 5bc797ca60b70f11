//! A scan whose match is doubtful is reported but kept out of the map
//! (`OdometryParams::doubtful_match_deg`).

use lidarcal_core::{se3, PointCloud, Pose, Vec3, Vec6};
use lidarcal_odometry::{Odometry, OdometryParams};
use nalgebra::Point3;

/// A 12 x 9 x 4 m room with a pillar, sampled every 10 cm, seen from `world_from_sensor`.
fn room(world_from_sensor: &Pose) -> PointCloud {
    let mut world = Vec::new();
    let step = 0.1;
    let grid = |a: f64, b: f64| {
        let (na, nb) = ((a / step) as usize, (b / step) as usize);
        (0..=na).flat_map(move |i| (0..=nb).map(move |j| (i as f64 * step, j as f64 * step)))
    };
    for (u, v) in grid(12.0, 9.0) {
        world.push(Vec3::new(u - 6.0, v - 4.5, -1.0));
        world.push(Vec3::new(u - 6.0, v - 4.5, 3.0));
    }
    for (u, v) in grid(12.0, 4.0) {
        world.push(Vec3::new(u - 6.0, -4.5, v - 1.0));
        world.push(Vec3::new(u - 6.0, 4.5, v - 1.0));
    }
    for (u, v) in grid(9.0, 4.0) {
        world.push(Vec3::new(-6.0, u - 4.5, v - 1.0));
        world.push(Vec3::new(6.0, u - 4.5, v - 1.0));
    }
    for (u, v) in grid(1.0, 4.0) {
        world.push(Vec3::new(2.5 + u, 1.5, v - 1.0));
        world.push(Vec3::new(2.5, 1.5 + u, v - 1.0));
    }
    let sensor_from_world = world_from_sensor.inverse();
    PointCloud::from_points(
        world
            .iter()
            .map(|w| (sensor_from_world * Point3::from(*w)).coords)
            .collect(),
    )
}

/// Odometry over three scans, the second moved and matched with a single iteration (so the
/// match is stopped while it still moves, which adds its last step to the covariance);
/// returns whether each scan went into the map.
fn run(doubtful_match_deg: f64) -> Vec<bool> {
    let mut odo = Odometry::new(OdometryParams {
        max_iterations: 1,
        deskew: false,
        coarse_voxel_m: 0.0,
        doubtful_match_deg,
        ..Default::default()
    });
    let moved = se3::exp(&Vec6::new(0.3, 0.1, 0.0, 0.0, 0.0, 0.05));
    [Pose::identity(), moved, moved * moved]
        .iter()
        .map(|p| odo.process(&room(p)).expect("registered").in_map)
        .collect()
}

#[test]
fn a_match_stopped_while_moving_is_kept_out_of_the_map_only_when_asked() {
    // The first scan founds the map. A threshold far below any step: every later match that
    // had not settled is doubtful. Off (0): every scan goes in.
    let strict = run(1e-9);
    assert!(strict[0]);
    assert!(strict[1..].iter().all(|in_map| !in_map), "{strict:?}");
    assert!(run(0.0).iter().all(|&in_map| in_map));
    // A generous threshold: single small steps are not doubtful.
    assert!(run(20.0).iter().all(|&in_map| in_map));
}
