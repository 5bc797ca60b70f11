//! Per-point covariances and normals from the k nearest neighbours, regularised as in GICP
//! (Segal et al. 2009, sec. III-B): the eigenvalues are replaced by `(eps, 1, 1)` so that each
//! point is a small disc of its local plane.

use crate::index::KdIndex;
use lidarcal_core::{Mat3, Vec3};
use rayon::prelude::*;

/// Smallest eigenvalue of a regularised covariance (relative to the in-plane ones).
pub const PLANE_EPSILON: f64 = 1e-3;

/// Covariance and normal of each point from its `k` neighbours in `index` (built over
/// `points`). Points with fewer than 5 neighbours get an isotropic covariance and a zero normal.
pub fn estimate(points: &[Vec3], index: &KdIndex, k: usize) -> (Vec<Mat3>, Vec<Vec3>) {
    estimate_at(points, points, index, k)
}

/// [`estimate`] at the points `at` from their `k` neighbours among `points` (indexed by
/// `index`): the shape of a dense cloud's surfaces at a sparser cloud's points, for the cost of
/// the sparse cloud's searches.
pub fn estimate_at(
    at: &[Vec3],
    points: &[Vec3],
    index: &KdIndex,
    k: usize,
) -> (Vec<Mat3>, Vec<Vec3>) {
    at.par_iter()
        .map(|p| match sample_covariance(p, points, index, k) {
            Some(c) => regularise(&c),
            None => (Mat3::identity(), Vec3::zeros()),
        })
        .unzip()
}

/// The sample covariance of the `k` neighbours of `p` among `points`; `None` below 5.
fn sample_covariance(p: &Vec3, points: &[Vec3], index: &KdIndex, k: usize) -> Option<Mat3> {
    let nn = index.knn(p, k);
    if nn.len() < 5 {
        return None;
    }
    let mean: Vec3 = nn.iter().map(|&i| points[i]).sum::<Vec3>() / nn.len() as f64;
    let mut c = Mat3::zeros();
    for &i in &nn {
        let d = points[i] - mean;
        c += d * d.transpose();
    }
    Some(c / nn.len() as f64)
}

/// `(eps, 1, 1)`-regularised covariance and unit normal of a sample covariance.
pub fn regularise(c: &Mat3) -> (Mat3, Vec3) {
    let n = smallest_eigenvector(c);
    let reg = Mat3::identity() - n * n.transpose() * (1.0 - PLANE_EPSILON);
    (reg, n)
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix, in closed form
/// (trigonometric eigenvalues, Smith 1961; the vector as the largest cross product of two
/// rows of `C - lambda I`), with an iterative fallback for (near-)repeated eigenvalues.
pub fn smallest_eigenvector(c: &Mat3) -> Vec3 {
    let p1 = c[(0, 1)].powi(2) + c[(0, 2)].powi(2) + c[(1, 2)].powi(2);
    let q = c.trace() / 3.0;
    let p2 = (c[(0, 0)] - q).powi(2) + (c[(1, 1)] - q).powi(2) + (c[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p > 1e-12 * q.abs().max(1e-300) {
        let b = (c - Mat3::identity() * q) / p;
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        // Smallest of the three eigenvalues q + 2p cos(phi + 2k pi / 3).
        let lambda = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        let m = c - Mat3::identity() * lambda;
        let (r0, r1, r2) = (
            m.row(0).transpose(),
            m.row(1).transpose(),
            m.row(2).transpose(),
        );
        let cands = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
        let best = cands
            .iter()
            .max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))
            .copied()
            .unwrap_or_else(Vec3::zeros);
        let n2 = best.norm_squared();
        // A well-separated smallest eigenvalue gives a large cross product.
        if n2 > 1e-12 * (p * p).powi(2) {
            return best / n2.sqrt();
        }
    }
    let eig = c.symmetric_eigen();
    eig.eigenvectors.column(eig.eigenvalues.imin()).into()
}

/// Covariances and normals of voxel-downsampled `points` (at most one per voxel of
/// `voxel_m`) from the points in the 3x3x3 block of voxels around each: a fixed-radius
/// neighbourhood found by 27 hash lookups instead of a kd-tree search. Points with fewer than
/// 5 neighbours get an isotropic covariance and a zero normal.
pub fn estimate_voxel_neighbourhood(points: &[Vec3], voxel_m: f64) -> (Vec<Mat3>, Vec<Vec3>) {
    use crate::voxel::packed_key;
    let inv = 1.0 / voxel_m;
    let mut cells: rustc_hash::FxHashMap<u64, u32> = rustc_hash::FxHashMap::default();
    cells.reserve(points.len());
    for (i, p) in points.iter().enumerate() {
        cells.insert(packed_key(p, inv), i as u32);
    }
    points
        .par_iter()
        .with_min_len(512)
        .map(|p| {
            let (mut n, mut sum, mut outer) = (0u32, Vec3::zeros(), Mat3::zeros());
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let q = p + Vec3::new(dx as f64, dy as f64, dz as f64) * voxel_m;
                        if let Some(&j) = cells.get(&packed_key(&q, inv)) {
                            let r = points[j as usize];
                            n += 1;
                            sum += r;
                            outer += r * r.transpose();
                        }
                    }
                }
            }
            if n < 5 {
                return (Mat3::identity(), Vec3::zeros());
            }
            let mean = sum / n as f64;
            let c = outer / n as f64 - mean * mean.transpose();
            regularise(&c)
        })
        .unzip()
}

/// Covariances and normals of `points` from every point in the 3x3x3 block of cells of
/// `cell_m` around each (points of any density; `cell_m` can be several times their spacing):
/// the cells' moments (count, sum, sum of outer products) are summed once, so a point costs
/// 27 hash lookups whatever its neighbourhood holds. Why a neighbourhood wider than the
/// downsampling: on a sparse spinning lidar a small one holds a single ring, a line whose
/// second direction is the range noise along the rays, and its disc is tilted toward the
/// lidar by about the beam's elevation (on a floor seen on one side, a tilt and a height
/// error of the match: see `lidarcal_refine`'s `covariance_cell_m`). Points with fewer than 5
/// neighbours get an isotropic covariance and a zero normal.
pub fn estimate_cell_moments(points: &[Vec3], cell_m: f64) -> (Vec<Mat3>, Vec<Vec3>) {
    use crate::voxel::packed_key;
    let inv = 1.0 / cell_m;
    let mut cells: rustc_hash::FxHashMap<u64, (u32, Vec3, Mat3)> = rustc_hash::FxHashMap::default();
    cells.reserve(points.len() / 4 + 1);
    for p in points {
        let m = cells
            .entry(packed_key(p, inv))
            .or_insert((0, Vec3::zeros(), Mat3::zeros()));
        m.0 += 1;
        m.1 += p;
        m.2 += p * p.transpose();
    }
    points
        .par_iter()
        .with_min_len(512)
        .map(|p| {
            let (mut n, mut sum, mut outer) = (0u32, Vec3::zeros(), Mat3::zeros());
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let q = p + Vec3::new(dx as f64, dy as f64, dz as f64) * cell_m;
                        if let Some((k, s, o)) = cells.get(&packed_key(&q, inv)) {
                            n += k;
                            sum += s;
                            outer += o;
                        }
                    }
                }
            }
            if n < 5 {
                return (Mat3::identity(), Vec3::zeros());
            }
            let mean = sum / n as f64;
            let c = outer / n as f64 - mean * mean.transpose();
            regularise(&c)
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_normal_matches_iterative() {
        let cases = [
            Mat3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 0.1),
            Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1e-4),
            Mat3::new(2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0),
            Mat3::new(1e-6, 0.0, 0.0, 0.0, 5.0, 1.0, 0.0, 1.0, 5.0),
        ];
        for c in cases {
            let n = smallest_eigenvector(&c);
            let eig = c.symmetric_eigen();
            let lmin = eig.eigenvalues.min();
            assert!((n.norm() - 1.0).abs() < 1e-9);
            assert!((c * n - n * lmin).norm() < 1e-6 * c.norm(), "{c}");
        }
    }

    /// A VLP-16's floor half seen on one side: rings every 2 deg of elevation from a lidar
    /// 1.35 m up, 0.2 deg of azimuth, 1 cm of range noise along the rays, downsampled to 0.1
    /// m. The block of 0.1 m voxels around a point holds one ring, and its disc tilts toward
    /// the lidar; 0.8 m cells span the ring's curvature and neighbouring rings and keep the
    /// floor level (measured: 11.8 deg on 403 points with a normal, 0.16 deg on all 1,059).
    #[test]
    fn wide_cells_keep_a_ring_sampled_floor_level() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let height = 1.35;
        let mut raw = Vec::new();
        for beam in 0..4 {
            let elevation = (-15.0f64 + 2.0 * beam as f64).to_radians();
            for k in 0..900 {
                // Azimuths -90..+90 deg: the floor on one side only.
                let azimuth = (-90.0 + 0.2 * k as f64).to_radians();
                let ray = Vec3::new(
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                );
                let range = height / -elevation.sin() + noise.sample(&mut rng);
                raw.push(ray * range);
            }
        }
        let points = crate::voxel::voxel_downsample_centroid(&raw, 0.1);
        let mean_tilt_deg = |normals: &[Vec3]| {
            let tilts: Vec<f64> = normals
                .iter()
                .filter(|n| n.norm() > 0.5)
                .map(|n| n.z.abs().min(1.0).acos().to_degrees())
                .collect();
            (tilts.iter().sum::<f64>() / tilts.len() as f64, tilts.len())
        };
        let (narrow, n_narrow) = mean_tilt_deg(&estimate_voxel_neighbourhood(&points, 0.1).1);
        let (wide, n_wide) = mean_tilt_deg(&estimate_cell_moments(&points, 0.8).1);
        assert!(
            n_wide > points.len() * 9 / 10,
            "{n_wide} of {}",
            points.len()
        );
        assert!(wide < 0.5, "0.8 m cells: mean tilt {wide} deg");
        assert!(
            narrow > 8.0,
            "0.1 m block: mean tilt {narrow} deg over {n_narrow}"
        );
    }

    #[test]
    fn cell_moments_give_a_dense_plane_its_normal() {
        let normal = Vec3::new(0.0, 0.3, 1.0).normalize();
        let points: Vec<Vec3> = (0..40)
            .flat_map(|i| (0..40).map(move |j| (i, j)))
            .map(|(i, j)| Vec3::new(i as f64 * 0.05, j as f64 * 0.05, -0.3 * j as f64 * 0.05))
            .collect();
        let (_, normals) = estimate_cell_moments(&points, 0.3);
        for n in &normals {
            assert!(n.dot(&normal).abs() > 1.0 - 1e-9, "{n}");
        }
        // Too few points around: isotropic, no normal.
        let (covs, normals) = estimate_cell_moments(&points[..3], 0.3);
        assert_eq!(covs[0], Mat3::identity());
        assert_eq!(normals[0], Vec3::zeros());
    }

    #[test]
    fn covariances_at_a_sparse_subset_see_the_dense_surface() {
        // A tilted plane sampled on a 5 cm grid; every 7th point's covariance from the grid's
        // neighbours has the plane's normal, as the grid's own estimate does.
        let normal = Vec3::new(0.0, 0.3, 1.0).normalize();
        let points: Vec<Vec3> = (0..40)
            .flat_map(|i| (0..40).map(move |j| (i, j)))
            .map(|(i, j)| {
                let (x, y) = (i as f64 * 0.05, j as f64 * 0.05);
                Vec3::new(x, y, -0.3 * y)
            })
            .collect();
        let index = KdIndex::new(&points);
        let at: Vec<Vec3> = points.iter().step_by(7).copied().collect();
        let (covs, normals) = estimate_at(&at, &points, &index, 10);
        let (all_covs, _) = estimate(&points, &index, 10);
        assert_eq!(covs.len(), at.len());
        for (k, n) in normals.iter().enumerate() {
            assert!(n.dot(&normal).abs() > 1.0 - 1e-9, "{n}");
            assert!((covs[k] - all_covs[7 * k]).norm() < 1e-12);
        }
    }
}
