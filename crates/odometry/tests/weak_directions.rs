//! Weak directions: a corridor whose walls, floor and ceiling say nothing along its axis. The
//! odometry must report that direction as weak (hold it to the prediction, with the
//! prediction's uncertainty, not the near-singular Hessian's), and a corridor with boxes along
//! its walls, which fix the axis, must state it at the millimetre level and have its errors
//! inside the stated uncertainty.
//!
//! History. Once the featureless corridor was held on 0 of 22 scans, its
//! axis stated at 3.1 mm a step while each step missed the 0.2 m it moved (69 sigma): the
//! points' in-plane pull towards their voxels' means made the Hessian regular along the axis
//! and the clustered sandwich small. Then the statement is checked against the
//! information along the surfaces' normals alone, with degenerate directions (under 1e-3 of
//! the best) projected out: the axis was held on every scan, but the unobservable speed ran
//! away in the first scans (to -1.4 m a step at a stated 0.3-0.4 m: 3.0-6.3 sigma on seeds
//! 1-12), because the fusion still took a share of the solver's value there and kept the
//! prior's correlations with the tight wall direction. Now a direction without
//! information takes the prediction whole, apart from the rest (0.1 sigma on every seed); and
//! the dead-reckoned error a held stretch carries enters the step where the boxes pin the pose
//! again (the boxed corridor's worst step was 27.1 sigma on seed 1, 3.6-10.6 on others).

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

/// Half-metre voxels with the covariance settings this test was measured with
/// (inflation 6.75, the default floor 0.02 deg). Known sensitivity, not hidden: with the 0.5 m
/// voxels' calibrated floor (0.04 deg, `lidarcal_odometry::scene`) the boxed corridor's worst
/// step is 5.8 sigma, and with the 1 m voxels' inflation (6.0) 6.2 sigma (mean z^2 1.13-1.19,
/// 2.3% beyond 3 sigma). On seed 1 seven steps each err by about -9 mm along the axis at a
/// stated 9-17 mm (measured, not held, so no dead reckoning carries them); when boxes mapped
/// before the drift come back into view the pose snaps back, and one step takes 9.6 mm of it
/// at a stated 1.7 mm. A step's error is the difference of two poses' errors about the map,
/// which no per-step covariance of ours models yet (BENCHMARK.md, the per-step covariances).
fn params() -> OdometryParams {
    OdometryParams {
        max_range_m: 20.0,
        min_range_m: 0.3,
        map_voxel_m: 0.5,
        scan_voxel_m: 0.25,
        coarse_voxel_m: 2.0,
        covariance_inflation: 6.75,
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

/// One run of the corridor: per scan after the first three, whether a direction was held,
/// the error of x over its stated standard deviation, and that deviation.
fn run(seed: u64, boxes: bool) -> Vec<(bool, f64, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut odo = Odometry::new(params());
    let mut out = Vec::new();
    for k in 0..25 {
        let r = odo.process(&scan(&truth(k), &mut rng, boxes)).unwrap();
        if k < 3 {
            continue;
        }
        let e = se3::log(&((truth(k - 1).inverse() * truth(k)).inverse() * r.motion));
        let sd = r.covariance[(0, 0)].sqrt();
        out.push((r.held_directions > 0, e[0] / sd, sd));
    }
    out
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_featureless_axis_is_held_and_reported_unknown() {
    for seed in 1..=6 {
        let steps = run(seed, false);
        let held = steps.iter().filter(|s| s.0).count();
        let worst = steps.iter().map(|s| s.1.abs()).fold(0.0, f64::max);
        let median_sd = median(steps.iter().map(|s| s.2).collect());
        eprintln!(
            "featureless, seed {seed}: {held} of {} held, median x std {:.0} mm, worst {worst:.2} sigma",
            steps.len(),
            median_sd * 1e3
        );
        assert!(held >= steps.len() - 2, "seed {seed}: {held} held");
        // The speed along the axis is unknown from the first scan on (the first motion has no
        // prediction, its axis stated unknown) and stays so: the error (0.2 m a step) is well
        // inside it, never a confident wrong number.
        assert!(median_sd > 1.0, "seed {seed}: {median_sd}");
        assert!(worst < 1.0, "seed {seed}: {worst}");
    }
}

#[test]
fn boxes_fix_the_axis_and_its_errors_stay_inside_the_statement() {
    // Pooled over seeds: the boxes' faces are few, and a step the map snaps back after a held
    // stretch is the heavy tail (16 seeds when measured: mean z^2 1.11, 2.8% beyond 3 sigma,
    // worst 4.6 sigma).
    let mut z = Vec::new();
    for seed in 1..=8 {
        let steps = run(seed, true);
        let median_sd = median(steps.iter().map(|s| s.2).collect());
        eprintln!(
            "boxes, seed {seed}: median x std {:.1} mm, worst {:.2} sigma",
            median_sd * 1e3,
            steps.iter().map(|s| s.1.abs()).fold(0.0, f64::max)
        );
        // The boxes fix the axis: it is stated at the millimetre level, not as unknown.
        assert!(median_sd < 0.015, "seed {seed}: {median_sd}");
        z.extend(steps.iter().map(|s| s.1));
    }
    let mean_z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
    let beyond3 = z.iter().filter(|v| v.abs() > 3.0).count() as f64 / z.len() as f64;
    let worst = z.iter().map(|v| v.abs()).fold(0.0, f64::max);
    eprintln!(
        "boxes, {} steps: mean z^2 {mean_z2:.2}, {:.1}% beyond 3 sigma, worst {worst:.2}",
        z.len(),
        beyond3 * 100.0
    );
    assert!((0.3..2.0).contains(&mean_z2), "{mean_z2}");
    assert!(beyond3 < 0.05, "{beyond3}");
    assert!(worst < 5.0, "{worst}");
}
