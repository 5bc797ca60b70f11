//! The consistency of one lidar's points with the other lidars' in one window, without
//! ground truth: how far they lie from the others' surfaces, how many fall where the others'
//! rays saw free space, and what merging them does to the local map's entropy (CorAl,
//! Adolfsson et al. 2021, "CorAl: Introspection for robust radar and lidar perception in
//! diverse environments using differential entropy"; mean map entropy, Droeschel and
//! Behnke's MME as used by Razlaw et al. 2015) and to its planes' thickness.

use crate::params::EvaluateParams;
use lidarcal_core::{Mat3, Vec3};
use lidarcal_octree::{Occupancy, Octree};
use lidarcal_registration::index::KdIndex;
use std::sync::OnceLock;

/// The metrics, each lower for a more consistent calibration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    /// Robust RMS of the lidar's points' distances to the others' local planes [m].
    PointToPlane,
    /// Share of the lidar's points (among those in cells the others observed) in cells the
    /// others' rays passed through as free.
    FreeSpace,
    /// CorAl: the joint cloud's differential entropy less each cloud's own, per point [nats].
    Coral,
    /// Mean map entropy of the merged local map where the lidars overlap [nats].
    Entropy,
    /// Mean plane variance of the merged local map where they overlap (the smallest
    /// eigenvalue of each neighbourhood's covariance) [m^2].
    PlaneVariance,
}

impl Metric {
    /// Every metric, in the order tables show them.
    pub const ALL: [Metric; 5] = [
        Metric::PointToPlane,
        Metric::FreeSpace,
        Metric::Coral,
        Metric::Entropy,
        Metric::PlaneVariance,
    ];

    /// The name in `evaluation.json` and `sensitivity.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Metric::PointToPlane => "point_to_plane_rms_m",
            Metric::FreeSpace => "free_space_conflict_share",
            Metric::Coral => "coral_nats",
            Metric::Entropy => "entropy_nats",
            Metric::PlaneVariance => "plane_variance_m2",
        }
    }

    /// A short label for tables.
    pub fn label(self) -> &'static str {
        match self {
            Metric::PointToPlane => "point-to-plane",
            Metric::FreeSpace => "free-space conflict",
            Metric::Coral => "CorAl",
            Metric::Entropy => "map entropy",
            Metric::PlaneVariance => "plane variance",
        }
    }

    /// Every metric here is better lower.
    pub fn lower_is_better(self) -> bool {
        true
    }

    /// A value in words with its unit.
    pub fn show(self, v: f64) -> String {
        match self {
            Metric::PointToPlane => format!("{:.2} cm", v * 100.0),
            Metric::FreeSpace => format!("{:.2}%", v * 100.0),
            Metric::Coral | Metric::Entropy => format!("{v:.3} nats"),
            Metric::PlaneVariance => format!("{:.2} cm^2", v * 1e4),
        }
    }
}

/// One window's values (`None` where the window holds too little overlap for the metric).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Values(pub [Option<f64>; 5]);

impl Values {
    /// The value of `m`.
    pub fn get(&self, m: Metric) -> Option<f64> {
        self.0[m as usize]
    }
}

/// Fewest points a window's metric rests on.
const MIN_POINTS: usize = 30;
/// Fewest neighbours a covariance is formed from.
const MIN_NEIGHBOURS: usize = 5;
/// Neighbours asked of each cloud's kd-tree before the radius is applied.
const NEIGHBOURS: usize = 20;
/// Neighbours of a surface point its plane is fitted to.
const PLANE_NEIGHBOURS: usize = 12;
/// A neighbourhood is a plane when its smallest eigenvalue is under this share of the
/// middle one (a crease or a corner gives no normal to measure a distance along).
const PLANARITY: f64 = 0.1;
/// Added to every covariance before its entropy is taken [m^2]: a plane's covariance is
/// nearly singular, and its entropy would follow the rounding of its smallest eigenvalue.
const ENTROPY_FLOOR_M2: f64 = 1e-5;

/// The other lidars in one window: their thinned points with a kd-tree and each point's
/// plane (fitted when first needed), the octree of their rays, and the points of theirs near
/// the evaluated lidar that CorAl and the entropy query.
pub struct Surfaces {
    points: Vec<Vec3>,
    index: KdIndex,
    normals: Vec<OnceLock<Option<Vec3>>>,
    octree: Octree,
    queries: Vec<usize>,
}

impl Surfaces {
    /// From the others' scans (each its sensor's origin and its points, the window's frame)
    /// and the evaluated lidar's points where the run places it (choosing the overlap's
    /// queries once, so that every placement is judged at the same points).
    pub fn new(
        others: &[(Vec3, Vec<Vec3>)],
        near: &[Vec3],
        params: &EvaluateParams,
    ) -> Option<Self> {
        let mut octree = Octree::new(&params.free_space);
        let mut points = Vec::new();
        for (origin, pts) in others {
            let thin = lidarcal_registration::voxel::voxel_downsample(pts, params.surface_voxel_m);
            let rays: Vec<[f64; 3]> = thin.iter().map(|p| [p.x, p.y, p.z]).collect();
            octree.insert_scan(
                [origin.x, origin.y, origin.z],
                &rays,
                Some(params.max_range_m),
            );
            points.extend(thin);
        }
        let points =
            lidarcal_registration::voxel::voxel_downsample(&points, params.surface_voxel_m);
        if points.len() < MIN_POINTS || near.is_empty() {
            return None;
        }
        let index = KdIndex::new(&points);
        let near_index = KdIndex::new(near);
        let r2 = params.radius_m * params.radius_m;
        let close: Vec<usize> = (0..points.len())
            .filter(|&i| {
                near_index
                    .nearest(&points[i])
                    .is_some_and(|(_, d2)| d2 <= r2)
            })
            .collect();
        let queries = every_nth(&close, params.max_queries);
        Some(Self {
            normals: (0..points.len()).map(|_| OnceLock::new()).collect(),
            points,
            index,
            octree,
            queries,
        })
    }

    /// Point `i`'s plane normal, or `None` where its neighbourhood is not a plane.
    fn normal(&self, i: usize) -> Option<Vec3> {
        *self.normals[i].get_or_init(|| {
            let nb = self.index.knn(&self.points[i], PLANE_NEIGHBOURS);
            let pts: Vec<Vec3> = nb.iter().map(|&j| self.points[j]).collect();
            let (_, cov) = moments(&pts)?;
            let eig = cov.symmetric_eigen();
            let mut order = [0, 1, 2];
            order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
            let (l0, l1) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
            (l1 > 0.0 && l0 < PLANARITY * l1)
                .then(|| eig.eigenvectors.column(order[0]).into_owned())
        })
    }
}

/// Every `n`-th of `v` so that at most `max` remain.
fn every_nth<T: Copy>(v: &[T], max: usize) -> Vec<T> {
    let step = v.len().div_ceil(max.max(1)).max(1);
    v.iter().step_by(step).copied().collect()
}

/// Mean and covariance of a few points (`None` under [`MIN_NEIGHBOURS`]).
fn moments(pts: &[Vec3]) -> Option<(Vec3, Mat3)> {
    if pts.len() < MIN_NEIGHBOURS {
        return None;
    }
    let n = pts.len() as f64;
    let mean = pts.iter().sum::<Vec3>() / n;
    let mut cov = Mat3::zeros();
    for p in pts {
        let d = p - mean;
        cov += d * d.transpose();
    }
    Some((mean, cov / n))
}

/// Differential entropy of a Gaussian with covariance `cov` (floored) [nats].
fn entropy(cov: &Mat3) -> f64 {
    let c = cov + Mat3::identity() * ENTROPY_FLOOR_M2;
    let two_pi_e = 2.0 * std::f64::consts::PI * std::f64::consts::E;
    0.5 * (two_pi_e.powi(3) * c.determinant().max(f64::MIN_POSITIVE)).ln()
}

/// Smallest eigenvalue of a symmetric 3x3.
fn smallest_eigenvalue(cov: &Mat3) -> f64 {
    cov.symmetric_eigen().eigenvalues.min()
}

/// The neighbours of `q` within `r2` (squared) in `cloud`.
fn within(q: &Vec3, points: &[Vec3], index: &KdIndex, r2: f64, out: &mut Vec<Vec3>) {
    for j in index.knn(q, NEIGHBOURS) {
        if (points[j] - q).norm_squared() <= r2 {
            out.push(points[j]);
        }
    }
}

/// The metrics of the evaluated lidar's points `mine` (the window's frame, placed as the
/// evaluation asks) against `surfaces`; `my_queries` are the indices of `mine` that CorAl
/// and the entropy query (the same for every placement).
pub fn lidar_metrics(
    mine: &[Vec3],
    my_queries: &[usize],
    surfaces: &Surfaces,
    params: &EvaluateParams,
) -> Values {
    let mut out = Values::default();
    // Point to plane, and free space.
    let (mut sum, mut n) = (0.0, 0usize);
    let (mut free, mut observed) = (0usize, 0usize);
    let c2 = params.truncation_m * params.truncation_m;
    let near2 = params.max_neighbour_m * params.max_neighbour_m;
    for p in mine {
        if let Some((j, d2)) = surfaces.index.nearest(p) {
            if d2 <= near2 {
                if let Some(normal) = surfaces.normal(j) {
                    let d = normal.dot(&(p - surfaces.points[j]));
                    sum += (d * d).min(c2);
                    n += 1;
                }
            }
        }
        match surfaces.octree.occupancy_at([p.x, p.y, p.z]) {
            Occupancy::Free => {
                free += 1;
                observed += 1;
            }
            Occupancy::Occupied => observed += 1,
            Occupancy::Unknown => {}
        }
    }
    if n >= MIN_POINTS {
        out.0[Metric::PointToPlane as usize] = Some((sum / n as f64).sqrt());
    }
    if observed >= MIN_POINTS {
        out.0[Metric::FreeSpace as usize] = Some(free as f64 / observed as f64);
    }
    // CorAl, the entropy and the plane variance at the overlap's queries.
    let mine_index = KdIndex::new(mine);
    let r2 = params.radius_m * params.radius_m;
    let (mut coral, mut ent, mut var, mut m) = (0.0, 0.0, 0.0, 0usize);
    let mut joint = Vec::new();
    let mut alone = Vec::new();
    let queries = my_queries.iter().map(|&i| (mine[i], true)).chain(
        surfaces
            .queries
            .iter()
            .map(|&i| (surfaces.points[i], false)),
    );
    for (q, is_mine) in queries {
        joint.clear();
        alone.clear();
        within(&q, mine, &mine_index, r2, &mut joint);
        let from_mine = joint.len();
        within(&q, &surfaces.points, &surfaces.index, r2, &mut joint);
        if is_mine {
            alone.extend_from_slice(&joint[..from_mine]);
        } else {
            alone.extend_from_slice(&joint[from_mine..]);
        }
        let (Some((_, cj)), Some((_, cs))) = (moments(&joint), moments(&alone)) else {
            continue;
        };
        let h = entropy(&cj);
        coral += h - entropy(&cs);
        ent += h;
        var += smallest_eigenvalue(&cj);
        m += 1;
    }
    if m >= MIN_POINTS {
        let m = m as f64;
        out.0[Metric::Coral as usize] = Some(coral / m);
        out.0[Metric::Entropy as usize] = Some(ent / m);
        out.0[Metric::PlaneVariance as usize] = Some(var / m);
    }
    out
}

/// The indices of `mine` CorAl and the entropy query: every n-th, at most `max_queries`.
pub fn query_indices(count: usize, params: &EvaluateParams) -> Vec<usize> {
    every_nth(&(0..count).collect::<Vec<_>>(), params.max_queries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A box room seen from two sensors: walls 4 m away, points with 5 mm noise.
    fn room(n: usize, rng: &mut impl Rng, shift: Vec3) -> Vec<Vec3> {
        let noise = rand_distr::Normal::new(0.0, 0.005).unwrap();
        let mut pts = Vec::new();
        for _ in 0..n {
            let (a, b): (f64, f64) = (rng.gen_range(-4.0..4.0), rng.gen_range(-1.0..2.0));
            let wall = rng.gen_range(0..4);
            let p = match wall {
                // Walls off the cells' faces, as a scene's walls are.
                0 => Vec3::new(4.027, a, b),
                1 => Vec3::new(-3.962, a, b),
                2 => Vec3::new(a, 4.013, b),
                _ => Vec3::new(a, -4.041, b),
            };
            let n = Vec3::new(rng.sample(noise), rng.sample(noise), rng.sample(noise));
            pts.push(p + n + shift);
        }
        pts
    }

    #[test]
    fn a_shifted_lidar_scores_worse_on_every_metric() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let params = EvaluateParams::default();
        let others = vec![(
            Vec3::new(0.5, 0.0, 0.5),
            room(100_000, &mut rng, Vec3::zeros()),
        )];
        let good = lidarcal_registration::voxel::voxel_downsample(
            &room(30_000, &mut rng, Vec3::zeros()),
            params.voxel_m,
        );
        let bad: Vec<Vec3> = good
            .iter()
            .map(|p| p + Vec3::new(0.03, -0.03, 0.0))
            .collect();
        let s = Surfaces::new(&others, &good, &params).expect("overlap");
        let q = query_indices(good.len(), &params);
        let (a, b) = (
            lidar_metrics(&good, &q, &s, &params),
            lidar_metrics(&bad, &q, &s, &params),
        );
        for m in Metric::ALL {
            let (va, vb) = (a.get(m).unwrap(), b.get(m).unwrap());
            assert!(va < vb, "{}: aligned {va} against shifted {vb}", m.name());
        }
        assert!(a.get(Metric::PointToPlane).unwrap() < 0.01);
        assert!(a.get(Metric::FreeSpace).unwrap() < 0.05, "{a:?}");
    }
}
