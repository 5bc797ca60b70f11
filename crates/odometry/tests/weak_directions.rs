//! Weak directions: a corridor whose walls, floor and ceiling say nothing along its axis. The
//! odometry must report that direction as weak (hold it to the prediction, with the
//! prediction's uncertainty, not the near-singular Hessian's), and a corridor with boxes along
//! its walls, which fix the axis, must state it at the millimetre level and have its errors
//! inside the stated uncertainty.
//!
//! A known defect, ignored until fixed (#13 item 1; run it with `cargo test --release -p
//! lidarcal-odometry --test weak_directions -- --ignored --nocapture`). At session 11 the
//! featureless corridor was held on 0 of 22 scans, its axis stated at 3.1 mm a step while each
//! step missed the 0.2 m it moved (69 sigma): the points' in-plane pull towards their voxels'
//! means made the Hessian regular along the axis and the clustered sandwich small. Since
//! session 12 the statement is checked against the information along the surfaces' normals
//! alone, with degenerate directions (under 1e-3 of the best) projected out: the axis is now
//! held on 22 of 22 scans at 0.31-0.55 m of std, and the boxed corridor's worst step is
//! 2.6 sigma (it was 14.5). Still failing: the featureless corridor's worst step is 5.1
//! sigma, because the unobservable speed runs away in the first scans (to -1.4 m a step) faster
//! than the prediction's uncertainty grows.

use lidarcal_core::{se3, PointCloud, Pose, Vec3, Vec6};
use lidarcal_odometry::{Odometry, OdometryParams};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Points on a 4 m wide, 3 m high corridor (no features along x), plus, when `boxes`, the
/// faces of boxes along its walls that fix x.
fn scan(world_from_sensor: &Pose, rng: &mut ChaCha8Rng, boxes: bool) -> PointCloud {
    let g = Normal::new(0.0, 0.01).unwrap();
    let sensor_from_world = world_from_sensor.inverse();
    let x0 = world_from_sensor.translation.vector.x;
    let mut pts = Vec::with_capacity(20_000);
    while pts.len() < 20_000 {
        let (u, v): (f64, f64) = (rng.gen(), rng.gen());
        let x = x0 - 20.0 + 40.0 * u;
        let w = match rng.gen_range(0..if boxes { 6 } else { 4 }) {
            0 => Vec3::new(x, -2.0, 3.0 * v),
            1 => Vec3::new(x, 2.0, 3.0 * v),
            2 => Vec3::new(x, -2.0 + 4.0 * v, 0.0),
            3 => Vec3::new(x, -2.0 + 4.0 * v, 3.0),
            // Box faces across the corridor every 5 m, 1.2 m deep into it from each wall.
            _ => {
                let bx = 5.0 * (x / 5.0).round();
                let side = if rng.gen::<bool>() { -2.0 } else { 0.8 };
                Vec3::new(bx, side + 1.2 * rng.gen::<f64>(), 2.0 * v)
            }
        };
        let p = (sensor_from_world * Point3::from(w)).coords;
        if p.norm() < 20.0 {
            pts.push(p + Vec3::new(g.sample(rng), g.sample(rng), g.sample(rng)));
        }
    }
    PointCloud::from_points(pts)
}

fn params() -> OdometryParams {
    OdometryParams {
        max_range_m: 20.0,
        min_range_m: 0.3,
        map_voxel_m: 0.5,
        scan_voxel_m: 0.25,
        coarse_voxel_m: 2.0,
        ..Default::default()
    }
}

/// Constant velocity along the corridor with a gentle sway.
fn truth(k: usize) -> Pose {
    let t = k as f64;
    se3::exp(&Vec6::new(
        0.2 * t,
        0.1 * (0.3 * t).sin(),
        1.5,
        0.0,
        0.0,
        0.02 * (0.2 * t).sin(),
    ))
}

#[test]
#[ignore = "known defect (#13 item 1): the featureless corridor's worst step is 5.1 sigma, its unobservable speed running away; see the module doc"]
fn the_corridor_axis_is_held_and_reported_weak_and_boxes_fix_it() {
    for boxes in [false, true] {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut odo = Odometry::new(params());
        let (mut held, mut frames, mut worst_z) = (0, 0, 0.0f64);
        let mut x_sd = Vec::new();
        for k in 0..25 {
            let r = odo.process(&scan(&truth(k), &mut rng, boxes)).unwrap();
            if k < 3 {
                continue;
            }
            frames += 1;
            held += usize::from(r.held_directions > 0);
            let e = se3::log(&((truth(k - 1).inverse() * truth(k)).inverse() * r.motion));
            let sd = r.covariance[(0, 0)].sqrt();
            x_sd.push(sd);
            worst_z = worst_z.max(e[0].abs() / sd);
        }
        x_sd.sort_by(f64::total_cmp);
        let median_sd = x_sd[x_sd.len() / 2];
        eprintln!("boxes {boxes}: {held} of {frames} frames held, median x std {:.2} mm, worst x error {worst_z:.1} sigma", median_sd * 1e3);
        if boxes {
            // The boxes fix the axis: it is stated at the millimetre level, not as unknown
            // (other directions may be held: the constant-velocity prediction is that good).
            assert!(median_sd < 0.01, "{median_sd}");
        } else {
            assert!(
                held >= frames - 2,
                "the featureless axis is held: {held} of {frames}"
            );
            // Reported with about the prediction's uncertainty (the change-of-motion floor is
            // 2 mm a scan), and the errors inside it.
            assert!(median_sd >= 0.002, "{median_sd}");
        }
        assert!(worst_z < 4.0, "{worst_z}");
    }
}
