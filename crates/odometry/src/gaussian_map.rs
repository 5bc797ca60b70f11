//! The local map: a hash of voxels, each the Gaussian of the points it received (their mean
//! and their averaged covariance, VGICP's "multi-distribution" voxel), capped at a number of
//! points per voxel (a full voxel still takes a much nearer view, optionally), and pruned
//! beyond a distance from the sensor.

use lidarcal_core::{Mat3, Pose, Vec3};
use lidarcal_registration::covariances::smallest_eigenvector;
use lidarcal_registration::target::{Element, Target};
use lidarcal_registration::voxel::voxel_of;
use rustc_hash::FxHashMap;

/// One voxel's accumulated points.
#[derive(Clone, Debug)]
pub struct Voxel {
    n: u32,
    /// Sum of the points' ranges from the sensor that saw them [m].
    range_sum: f64,
    sum: Vec3,
    cov_sum: Mat3,
    /// Cached mean.
    pub mean: Vec3,
    /// Cached averaged covariance.
    pub cov: Mat3,
    /// Cached inverse of `cov` (zero if singular): the metric that picks a point's voxel.
    pub info: Mat3,
    /// Cached unit eigenvector of `cov`'s smallest eigenvalue: the surface's normal (the
    /// covariance's check of what the normals see reads it for every matched point).
    pub normal: Vec3,
    /// Points entered since the cached values were formed (within one [`GaussianMap::insert`]).
    stale: bool,
}

/// The Gaussian voxel map (world frame).
#[derive(Clone, Debug)]
pub struct GaussianMap {
    voxel_m: f64,
    max_points: u32,
    closer_view_fraction: f64,
    /// Whether the voxels' normals are formed (see [`GaussianMap::without_normals`]).
    normals: bool,
    cells: FxHashMap<[i32; 3], Voxel>,
}

impl GaussianMap {
    /// An empty map of `voxel_m` voxels holding at most `max_points` points each.
    pub fn new(voxel_m: f64, max_points: u32) -> Self {
        Self {
            voxel_m,
            max_points,
            closer_view_fraction: 0.0,
            normals: true,
            cells: FxHashMap::default(),
        }
    }

    /// A map whose voxels form no normal (an eigen-decomposition per voxel per insertion) and
    /// whose elements offer none: for a map that only registers scans (a coarse map, a pass
    /// whose poses only deskew a later one), which no covariance's normals check reads.
    pub fn without_normals(mut self) -> Self {
        self.normals = false;
        self
    }

    /// A full voxel still takes a point seen from nearer than `fraction` of the mean range
    /// its points were seen from (0: a full voxel takes nothing; see
    /// [`crate::OdometryParams::closer_view_fraction`]).
    pub fn with_closer_view(mut self, fraction: f64) -> Self {
        self.closer_view_fraction = fraction;
        self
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

    /// Of the voxel containing `q` and the seven that share the corner nearest to `q`, the
    /// occupied one nearest to `q` in its own metric (`e^T C^-1 e`: the distance to its
    /// surface, not to its centroid), with its key. A point near a voxel's face then finds
    /// the surface across it; with the single lookup of VGICP's DIRECT1 a point whose voxel
    /// holds another surface (or none) is matched wrongly or not at all, and the cost jumps
    /// as points cross faces. Nearest by Euclidean distance to the means instead matched
    /// floor points to wall voxels at corners (steps 45% worse on the simulated tunnel).
    #[inline]
    pub fn nearest_keyed(&self, q: &Vec3) -> Option<([i32; 3], &Voxel)> {
        let key = voxel_of(q, self.voxel_m);
        let inv = 1.0 / self.voxel_m;
        let side = |c: f64, k: i32| if c * inv - k as f64 >= 0.5 { 1 } else { -1 };
        let (sx, sy, sz) = (side(q.x, key[0]), side(q.y, key[1]), side(q.z, key[2]));
        let mut best: Option<([i32; 3], &Voxel, f64)> = None;
        for dx in [0, sx] {
            for dy in [0, sy] {
                for dz in [0, sz] {
                    let k = [key[0] + dx, key[1] + dy, key[2] + dz];
                    if let Some(v) = self.cells.get(&k) {
                        let e = q - v.mean;
                        let d2 = e.dot(&(v.info * e));
                        if best.is_none_or(|b| d2 < b.2) {
                            best = Some((k, v, d2));
                        }
                    }
                }
            }
        }
        best.map(|(k, v, _)| (k, v))
    }

    /// Add sensor-frame `points` with covariances `covs` seen at `world_from_sensor`. The
    /// voxels' cached mean, covariance, inverse and normal are formed once per voxel at the
    /// end, from the sums, not after every point.
    pub fn insert(&mut self, points: &[Vec3], covs: &[Mat3], world_from_sensor: &Pose) {
        let r: Mat3 = world_from_sensor.rotation.to_rotation_matrix().into_inner();
        let t = world_from_sensor.translation.vector;
        let mut touched = Vec::new();
        for (p, c) in points.iter().zip(covs) {
            let q = r * p + t;
            let key = voxel_of(&q, self.voxel_m);
            let v = self.cells.entry(key).or_insert_with(|| Voxel {
                n: 0,
                range_sum: 0.0,
                sum: Vec3::zeros(),
                cov_sum: Mat3::zeros(),
                mean: q,
                cov: Mat3::identity(),
                info: Mat3::identity(),
                normal: Vec3::z(),
                stale: false,
            });
            let range = p.norm();
            if v.n >= self.max_points
                && range >= self.closer_view_fraction * v.range_sum / v.n as f64
            {
                continue;
            }
            v.n += 1;
            v.range_sum += range;
            v.sum += q;
            v.cov_sum += r * c * r.transpose();
            if !v.stale {
                v.stale = true;
                touched.push(key);
            }
        }
        for key in touched {
            if let Some(v) = self.cells.get_mut(&key) {
                v.stale = false;
                v.mean = v.sum / v.n as f64;
                v.cov = v.cov_sum / v.n as f64;
                v.info = v.cov.try_inverse().unwrap_or_else(Mat3::zeros);
                if self.normals {
                    v.normal = smallest_eigenvector(&v.cov);
                }
            }
        }
    }

    /// Drop voxels farther than `max_distance_m` from `origin`.
    pub fn prune(&mut self, origin: &Vec3, max_distance_m: f64) {
        let max2 = max_distance_m * max_distance_m;
        self.cells
            .retain(|_, v| (v.mean - origin).norm_squared() <= max2);
    }
}

/// The map as a registration target: a point's element is its voxel, chosen by
/// [`GaussianMap::nearest_keyed`], and the voxels are the clusters of the covariance.
impl Target for GaussianMap {
    type Key = [i32; 3];

    #[inline]
    fn correspond(&self, q: &Vec3) -> Option<Element<'_, [i32; 3]>> {
        let (key, v) = self.nearest_keyed(q)?;
        Some(Element {
            key,
            mean: &v.mean,
            cov: &v.cov,
            normal: self.normals.then_some(&v.normal),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 10x10 grid of points `origin + 0.05 (i u + j v)` with the plane-like covariance of
    /// the plane spanned by `u` and `v`.
    fn patch(origin: Vec3, u: Vec3, v: Vec3) -> (Vec<Vec3>, Vec<Mat3>) {
        let n = u.cross(&v).normalize();
        let cov = (Mat3::identity() - n * n.transpose()) * 0.01 + n * n.transpose() * 1e-5;
        let pts: Vec<Vec3> = (0..100)
            .map(|k| origin + (u * (k / 10) as f64 + v * (k % 10) as f64) * 0.05)
            .collect();
        let covs = vec![cov; pts.len()];
        (pts, covs)
    }

    #[test]
    fn a_point_finds_the_nearest_surface_across_voxel_faces() {
        let mut map = GaussianMap::new(1.0, 1000);
        // A floor at z = 1.02, just above the face between the voxel layers 0 and 1.
        let (p, c) = patch(Vec3::new(0.25, 0.25, 1.02), Vec3::x(), Vec3::y());
        map.insert(&p, &c, &Pose::identity());
        // A point 1 cm below it lies in the empty voxel under it.
        let below = Vec3::new(0.5, 0.5, 0.99);
        assert!(map.get(&below).is_none());
        let (key, v) = map.nearest_keyed(&below).expect("across the face");
        assert_eq!(key, [0, 0, 1]);
        assert!((v.mean.z - 1.02).abs() < 1e-9);
        // A wall in the next voxel whose centroid is nearer to the query than the floor's:
        // the floor, 1 cm away, still wins (distance to the surface, not to the centroid).
        let (p, c) = patch(Vec3::new(1.05, 0.25, 1.05), Vec3::y(), Vec3::z());
        map.insert(&p, &c, &Pose::identity());
        let q = Vec3::new(0.9, 0.5, 1.01);
        let wall = map
            .get(&Vec3::new(1.05, 0.5, 1.3))
            .expect("the wall's voxel");
        let floor = map
            .get(&Vec3::new(0.5, 0.5, 1.02))
            .expect("the floor's voxel");
        assert!((q - wall.mean).norm() < (q - floor.mean).norm());
        let (key, _) = map.nearest_keyed(&q).expect("a voxel");
        assert_eq!(key, [0, 0, 1]);
        // Nothing in reach.
        assert!(map.nearest_keyed(&Vec3::new(5.5, 5.5, 5.5)).is_none());
    }

    /// The cached values are those of the sums after each insertion, however its points
    /// arrived: the mean, the averaged covariance, its inverse and its normal.
    #[test]
    fn cached_values_follow_the_sums() {
        let (p, c) = patch(Vec3::new(0.1, 0.1, 0.3), Vec3::x(), Vec3::y());
        let mut map = GaussianMap::new(1.0, 1000);
        map.insert(&p[..40], &c[..40], &Pose::identity());
        map.insert(&p[40..], &c[40..], &Pose::identity());
        let v = map
            .get(&Vec3::new(0.3, 0.3, 0.3))
            .expect("the patch's voxel");
        let n = p.iter().filter(|q| voxel_of(q, 1.0) == [0, 0, 0]).count();
        assert_eq!(v.n as usize, n);
        let mean = p
            .iter()
            .filter(|q| voxel_of(q, 1.0) == [0, 0, 0])
            .sum::<Vec3>()
            / n as f64;
        assert!((v.mean - mean).norm() < 1e-12);
        assert!((v.cov - c[0]).norm() < 1e-12);
        assert!((v.info * v.cov - Mat3::identity()).norm() < 1e-9);
        assert!((v.normal.z.abs() - 1.0).abs() < 1e-9, "{:?}", v.normal);
        assert!(!v.stale);
    }

    /// A map without normals matches as the map with them (the same voxels, means,
    /// covariances and inverses) and offers no normal to a covariance's check.
    #[test]
    fn a_map_without_normals_matches_alike_and_offers_none() {
        let (p, c) = patch(Vec3::new(0.1, 0.1, 0.3), Vec3::x(), Vec3::y());
        let mut with = GaussianMap::new(1.0, 1000);
        let mut without = GaussianMap::new(1.0, 1000).without_normals();
        with.insert(&p, &c, &Pose::identity());
        without.insert(&p, &c, &Pose::identity());
        let q = Vec3::new(0.3, 0.3, 0.31);
        let (a, b) = (
            with.correspond(&q).expect("a voxel"),
            without.correspond(&q).expect("a voxel"),
        );
        assert_eq!((a.key, a.mean, a.cov), (b.key, b.mean, b.cov));
        assert!(a.normal.is_some() && b.normal.is_none());
    }

    /// A full voxel takes no more points from as far, but a view from less than the fraction
    /// of the range its points were seen from still enters; off (0), nothing does.
    #[test]
    fn a_full_voxel_takes_a_much_nearer_view_only_when_asked() {
        let cov = Mat3::identity() * 1e-4;
        // Five points at 20 m (sensor frame), then five at 5 m, all in the voxel at (20, 0, 0)
        // of the world: the far view from the origin, the near one from 15 m along x.
        let far: Vec<Vec3> = (0..5)
            .map(|k| Vec3::new(20.1, 0.1 * k as f64, 0.5))
            .collect();
        let near: Vec<Vec3> = (0..5)
            .map(|k| Vec3::new(5.1, 0.1 * k as f64 + 0.05, 0.5))
            .collect();
        let near_pose = Pose::from_parts(
            nalgebra::Translation3::new(15.0, 0.0, 0.0),
            nalgebra::UnitQuaternion::identity(),
        );
        let covs = vec![cov; 5];
        let count = |fraction: f64| {
            let mut map = GaussianMap::new(1.0, 5).with_closer_view(fraction);
            map.insert(&far, &covs, &Pose::identity());
            map.insert(&far, &covs, &Pose::identity());
            map.insert(&near, &covs, &near_pose);
            let v = map.get(&Vec3::new(20.5, 0.2, 0.5)).expect("the voxel");
            (v.n, v.mean.y)
        };
        // Off: full after the first five; the second far copy and the near view stay out.
        assert_eq!(count(0.0).0, 5);
        // 0.5: the near view (5 m against a mean of 20 m) enters, the second far copy does not.
        let (n, mean_y) = count(0.5);
        assert_eq!(n, 10);
        assert!((mean_y - 0.225).abs() < 1e-9, "{mean_y}");
    }
}
