//! Is the registration covariance honest? On synthetic scans of planes with known Gaussian
//! point noise, the normalised estimation error squared (NEES) of the estimate against the
//! known motion should average its expected value, 6 (acceptance: within [0.5, 2] x 6).

use lidarcal_core::{se3, Pose, Vec3, Vec6};
use lidarcal_registration::voxel::voxel_downsample_centroid;
use lidarcal_registration::{register, Factor, PreparedCloud, RegistrationParams};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Points on the walls, floor and ceiling of a 20 x 14 x 4 m room with two pillars, seen from
/// inside (uniform over each surface), in the room frame.
fn room(rng: &mut ChaCha8Rng, n: usize) -> Vec<Vec3> {
    let mut pts = Vec::with_capacity(n);
    while pts.len() < n {
        let (u, v): (f64, f64) = (rng.gen(), rng.gen());
        let p = match rng.gen_range(0..8) {
            0 => Vec3::new(-10.0, -7.0 + 14.0 * u, 4.0 * v),
            1 => Vec3::new(10.0, -7.0 + 14.0 * u, 4.0 * v),
            2 => Vec3::new(-10.0 + 20.0 * u, -7.0, 4.0 * v),
            3 => Vec3::new(-10.0 + 20.0 * u, 7.0, 4.0 * v),
            4 => Vec3::new(-10.0 + 20.0 * u, -7.0 + 14.0 * v, 0.0),
            5 => Vec3::new(-10.0 + 20.0 * u, -7.0 + 14.0 * v, 4.0),
            6 => Vec3::new(3.0, 2.0 + u, 4.0 * v),
            _ => Vec3::new(-4.0 + u, -3.0, 4.0 * v),
        };
        pts.push(p);
    }
    pts
}

fn noisy(points: &[Vec3], sensor_from_room: &Pose, sigma: f64, rng: &mut ChaCha8Rng) -> Vec<Vec3> {
    let g = Normal::new(0.0, sigma).unwrap();
    points
        .iter()
        .map(|p| {
            (sensor_from_room * Point3::from(*p)).coords
                + Vec3::new(g.sample(rng), g.sample(rng), g.sample(rng))
        })
        .collect()
}

#[test]
fn gicp_covariance_is_consistent_on_planes() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let trials = 40;
    let mut nees = 0.0;
    for _ in 0..trials {
        let scene = room(&mut rng, 40_000);
        let a_from_room = se3::exp(&Vec6::new(0.5, -0.3, 1.0, 0.0, 0.0, 0.2));
        let motion = se3::exp(&Vec6::new(0.6, 0.2, 0.05, 0.02, -0.01, 0.1)); // a_from_b
        let b_from_room = motion.inverse() * a_from_room;
        // Independent samples of the same surfaces for the two scans (no point is seen twice).
        let target = PreparedCloud::new(
            voxel_downsample_centroid(&noisy(&scene, &a_from_room, 0.02, &mut rng), 0.3),
            10,
        );
        let scene_b = room(&mut rng, 40_000);
        let source = PreparedCloud::new(
            voxel_downsample_centroid(&noisy(&scene_b, &b_from_room, 0.02, &mut rng), 0.3),
            10,
        );
        let params = RegistrationParams {
            factor: Factor::Gicp,
            max_correspondence_m: 1.0,
            ..Default::default()
        };
        let r = register(
            &target,
            &source,
            &(motion * se3::exp(&Vec6::new(0.1, -0.1, 0.05, 0.01, 0.01, -0.02))),
            &params,
        )
        .unwrap();
        let e = se3::log(&(motion.inverse() * r.target_from_source));
        nees += (r.covariance.try_inverse().unwrap() * e).dot(&e);
    }
    let mean = nees / trials as f64;
    eprintln!("mean NEES {mean:.2} (expected 6)");
    assert!((3.0..=12.0).contains(&mean), "{mean}");
}
