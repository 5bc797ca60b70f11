//! Nearest-neighbour search: an adapter over kiddo's immutable kd-tree.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use lidarcal_core::Vec3;
use std::num::NonZero;

/// A kd-tree over a point set.
pub struct KdIndex {
    tree: ImmutableKdTree<f64, u32, 3, 32>,
    len: usize,
}

impl KdIndex {
    /// Build over `points`.
    pub fn new(points: &[Vec3]) -> Self {
        let raw: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        Self {
            tree: ImmutableKdTree::new_from_slice(&raw),
            len: points.len(),
        }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Index and squared distance of the nearest point; `None` when empty.
    #[inline]
    pub fn nearest(&self, q: &Vec3) -> Option<(usize, f64)> {
        if self.len == 0 {
            return None;
        }
        let nn = self.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]);
        Some((nn.item as usize, nn.distance))
    }

    /// Indices of the `k` nearest points (fewer when the set is smaller).
    pub fn knn(&self, q: &Vec3, k: usize) -> Vec<usize> {
        let Some(k) = NonZero::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree
            .nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], k)
            .into_iter()
            .map(|n| n.item as usize)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        let pts: Vec<Vec3> = (0..500)
            .map(|i| {
                Vec3::new(
                    (i as f64 * 0.37).sin() * 5.0,
                    (i as f64 * 0.71).cos() * 5.0,
                    (i as f64 * 0.13).sin(),
                )
            })
            .collect();
        let idx = KdIndex::new(&pts);
        for q in [Vec3::new(0.3, -1.0, 0.2), Vec3::new(4.0, 4.0, 0.0)] {
            let brute = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (i, (p - q).norm_squared()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            let (i, d) = idx.nearest(&q).unwrap();
            assert!((d - brute.1).abs() < 1e-12 && (pts[i] - q).norm_squared() == d);
            let mut all: Vec<(usize, f64)> = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (i, (p - q).norm_squared()))
                .collect();
            all.sort_by(|a, b| a.1.total_cmp(&b.1));
            let mut knn = idx.knn(&q, 7);
            knn.sort_by(|a, b| {
                (pts[*a] - q)
                    .norm_squared()
                    .total_cmp(&(pts[*b] - q).norm_squared())
            });
            assert_eq!(knn, all.iter().take(7).map(|x| x.0).collect::<Vec<_>>());
        }
        assert!(KdIndex::new(&[]).nearest(&Vec3::zeros()).is_none());
    }
}
