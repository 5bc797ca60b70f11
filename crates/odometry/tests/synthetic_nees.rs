//! Odometry on synthetic scans of a corridor of planes with known Gaussian point noise: the
//! motions are recovered, and their covariances are within a factor 2 of honest (mean NEES in
//! [0.5, 2] x 6) with the default `covariance_inflation`. The inflation was once calibrated
//! here (mean 7.6 then); it is now calibrated on the simulated tunnel's ray-cast
//! scans against their truth (`bench/odometry_nees.py`: 6.75 with a 0.02 deg rotation floor),
//! which gives 5.7 here (the inflation 7.5 alone gave 9.9: the floor is what this scene's
//! well-determined rotations lacked). The two scenes' errors differ in shape (2 cm Gaussian
//! noise on planes here; 1 cm range noise, motion distortion and occlusion there), and the
//! tunnel is the closer to real data.

use lidarcal_core::{se3, PointCloud, Pose, Vec3, Vec6};
use lidarcal_odometry::{Odometry, OdometryParams};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Pillars (x, y, size) on a jittered 3 m grid of a 80 x 16 m hall, so that no stretch of
/// it looks like another.
fn pillars() -> Vec<(f64, f64, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut out = Vec::new();
    for i in 0..27 {
        for j in 0..5 {
            if rng.gen::<f64>() < 0.6 {
                out.push((
                    -10.0 + 3.0 * i as f64 + rng.gen_range(0.0..1.5),
                    -7.0 + 3.0 * j as f64 + rng.gen_range(0.0..1.5),
                    rng.gen_range(0.6..1.6),
                ));
            }
        }
    }
    out
}

/// A point on the floor, ceiling, walls or a pillar face of the hall.
fn surface_point(rng: &mut ChaCha8Rng, pillars: &[(f64, f64, f64)]) -> Vec3 {
    let (u, v): (f64, f64) = (rng.gen(), rng.gen());
    match rng.gen_range(0..6) {
        0 => Vec3::new(-10.0 + 90.0 * u, -8.0, 4.0 * v),
        1 => Vec3::new(-10.0 + 90.0 * u, 8.0, 4.0 * v),
        2 => Vec3::new(-10.0 + 90.0 * u, -8.0 + 16.0 * v, 0.0),
        3 => Vec3::new(-10.0 + 90.0 * u, -8.0 + 16.0 * v, 4.0),
        _ => {
            let (x, y, w) = pillars[rng.gen_range(0..pillars.len())];
            match rng.gen_range(0..4) {
                0 => Vec3::new(x + w * u, y, 4.0 * v),
                1 => Vec3::new(x + w * u, y + w, 4.0 * v),
                2 => Vec3::new(x, y + w * u, 4.0 * v),
                _ => Vec3::new(x + w, y + w * u, 4.0 * v),
            }
        }
    }
}

fn scan(
    world_from_sensor: &Pose,
    rng: &mut ChaCha8Rng,
    sigma: f64,
    pillars: &[(f64, f64, f64)],
) -> PointCloud {
    let g = Normal::new(0.0, sigma).unwrap();
    let sensor_from_world = world_from_sensor.inverse();
    let mut pts = Vec::with_capacity(40_000);
    while pts.len() < 40_000 {
        let w = surface_point(rng, pillars);
        let p = (sensor_from_world * Point3::from(w)).coords;
        if p.norm() < 25.0 {
            pts.push(p + Vec3::new(g.sample(rng), g.sample(rng), g.sample(rng)));
        }
    }
    PointCloud::from_points(pts)
}

#[test]
fn motions_are_recovered_with_consistent_covariances() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let params = OdometryParams {
        max_range_m: 25.0,
        min_range_m: 0.5,
        map_voxel_m: 0.5,
        scan_voxel_m: 0.3,
        coarse_voxel_m: 2.0,
        ..Default::default()
    };
    let mut odo = Odometry::new(params);
    let pillars = pillars();
    let truth: Vec<Pose> = (0..40)
        .map(|k| {
            let t = k as f64;
            se3::exp(&Vec6::new(
                0.8 * t,
                0.3 * (0.3 * t).sin(),
                1.5 + 0.05 * (0.5 * t).sin(),
                0.01 * (0.7 * t).sin(),
                0.01 * (0.4 * t).cos(),
                0.05 * (0.2 * t).sin(),
            ))
        })
        .collect();
    let (mut nees, mut n, mut worst_t, mut worst_r) = (0.0, 0, 0.0f64, 0.0f64);
    let mut errors = Vec::new();
    for k in 0..truth.len() {
        let r = odo
            .process(&scan(&truth[k], &mut rng, 0.02, &pillars))
            .unwrap();
        if k == 0 {
            continue;
        }
        let true_motion = truth[k - 1].inverse() * truth[k];
        let e = se3::log(&(true_motion.inverse() * r.motion));
        errors.push(e.fixed_rows::<3>(0).norm());
        worst_t = worst_t.max(e.fixed_rows::<3>(0).norm());
        worst_r = worst_r.max(e.fixed_rows::<3>(3).norm());
        if k >= 3 {
            let v = (r.covariance.try_inverse().unwrap() * e).dot(&e);
            nees += v;
            n += 1;
        }
    }
    let mean = nees / n as f64;
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    eprintln!("median motion error {:.2} cm, worst {:.2} cm {:.3} deg; mean NEES {mean:.2} over {n} frames", median * 100.0, worst_t * 100.0, worst_r.to_degrees());
    assert!(median < 0.01 && worst_t < 0.1 && worst_r < 0.2f64.to_radians());
    assert!((3.0..=12.0).contains(&mean), "mean NEES {mean}");
}
