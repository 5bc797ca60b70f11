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
    points
        .par_iter()
        .map(|p| {
            let nn = index.knn(p, k);
            if nn.len() < 5 {
                return (Mat3::identity(), Vec3::zeros());
            }
            let mean: Vec3 = nn.iter().map(|&i| points[i]).sum::<Vec3>() / nn.len() as f64;
            let mut c = Mat3::zeros();
            for &i in &nn {
                let d = points[i] - mean;
                c += d * d.transpose();
            }
            c /= nn.len() as f64;
            regularise(&c)
        })
        .unzip()
}

/// `(eps, 1, 1)`-regularised covariance and unit normal of a sample covariance.
pub fn regularise(c: &Mat3) -> (Mat3, Vec3) {
    let eig = c.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let n: Vec3 = eig.eigenvectors.column(k).into();
    let reg = Mat3::identity() - n * n.transpose() * (1.0 - PLANE_EPSILON);
    (reg, n)
}
