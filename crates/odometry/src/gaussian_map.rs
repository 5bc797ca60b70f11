//! The local map: a hash of voxels, each the Gaussian of the points it received (their mean
//! and their averaged covariance, VGICP's "multi-distribution" voxel), capped at a number of
//! points per voxel, and pruned beyond a distance from the sensor.

use lidarcal_core::{Mat3, Pose, Vec3};
use lidarcal_registration::voxel::voxel_of;
use rustc_hash::FxHashMap;

/// One voxel's accumulated points.
#[derive(Clone, Debug)]
pub struct Voxel {
    n: u32,
    sum: Vec3,
    cov_sum: Mat3,
    /// Cached mean.
    pub mean: Vec3,
    /// Cached averaged covariance.
    pub cov: Mat3,
}

/// The Gaussian voxel map (world frame).
#[derive(Clone, Debug)]
pub struct GaussianMap {
    voxel_m: f64,
    max_points: u32,
    cells: FxHashMap<[i32; 3], Voxel>,
}

impl GaussianMap {
    /// An empty map of `voxel_m` voxels holding at most `max_points` points each.
    pub fn new(voxel_m: f64, max_points: u32) -> Self {
        Self {
            voxel_m,
            max_points,
            cells: FxHashMap::default(),
        }
    }

    /// Voxel size [m].
    pub fn voxel_m(&self) -> f64 {
        self.voxel_m
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// The voxel containing `q`, if occupied.
    #[inline]
    pub fn get(&self, q: &Vec3) -> Option<&Voxel> {
        self.cells.get(&voxel_of(q, self.voxel_m))
    }

    /// The voxel containing `q` with its key, if occupied.
    #[inline]
    pub fn get_keyed(&self, q: &Vec3) -> Option<([i32; 3], &Voxel)> {
        let key = voxel_of(q, self.voxel_m);
        self.cells.get(&key).map(|v| (key, v))
    }

    /// Add sensor-frame `points` with covariances `covs` seen at `world_from_sensor`.
    pub fn insert(&mut self, points: &[Vec3], covs: &[Mat3], world_from_sensor: &Pose) {
        let r: Mat3 = world_from_sensor.rotation.to_rotation_matrix().into_inner();
        let t = world_from_sensor.translation.vector;
        for (p, c) in points.iter().zip(covs) {
            let q = r * p + t;
            let v = self
                .cells
                .entry(voxel_of(&q, self.voxel_m))
                .or_insert_with(|| Voxel {
                    n: 0,
                    sum: Vec3::zeros(),
                    cov_sum: Mat3::zeros(),
                    mean: q,
                    cov: Mat3::identity(),
                });
            if v.n >= self.max_points {
                continue;
            }
            v.n += 1;
            v.sum += q;
            v.cov_sum += r * c * r.transpose();
            v.mean = v.sum / v.n as f64;
            v.cov = v.cov_sum / v.n as f64;
        }
    }

    /// Drop voxels farther than `max_distance_m` from `origin`.
    pub fn prune(&mut self, origin: &Vec3, max_distance_m: f64) {
        let max2 = max_distance_m * max_distance_m;
        self.cells
            .retain(|_, v| (v.mean - origin).norm_squared() <= max2);
    }
}
