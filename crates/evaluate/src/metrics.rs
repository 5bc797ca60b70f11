//! The consistency of one lidar's points with the other lidars' in one window, without
//! ground truth: how far they lie from the others' surfaces, how many fall where the others'
//! rays saw free space, and what merging them does to the local map's entropy (CorAl,
//! Adolfsson et al. 2021, "CorAl: Introspection for robust radar and lidar perception in
//! diverse environments using differential entropy"; mean map entropy, Droeschel and
//! Behnke's MME as used by Razlaw et al. 2015) and to its planes' thickness.

use crate::params::EvaluateParams;
use lidarcal_core::{Mat3, Vec3};
use lidarcal_octree::{Occupancy, Octree};
use rustc_hash::FxHashMap;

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
            Metric::PointToPlane => format!("{:.2} mm", v * 1000.0),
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
/// How far before a point, along its own ray, the free-space test looks for the others'
/// surface it would lie behind [cells]: past the point's own cell, not past a wall's.
const OCCLUSION_CELLS: f64 = 1.5;
/// Fewest points a cell's covariance is formed from (the others' planes, the merged cell).
const MIN_CELL_POINTS: f64 = 5.0;
/// Fewest points of each side of a shared cell: a sparse lidar's thinned points put three or
/// four in a cell of a wall (their covariance floored by [`ENTROPY_FLOOR_M2`]).
const MIN_SIDE_POINTS: f64 = 3.0;
/// A cell's points form a plane when its smallest eigenvalue is under this share of the
/// middle one (a crease or a corner gives no normal to measure a distance along).
const PLANARITY: f64 = 0.1;
/// Added to every covariance before its entropy is taken [m^2]: a plane's covariance is
/// nearly singular, and its entropy would follow the rounding of its smallest eigenvalue.
const ENTROPY_FLOOR_M2: f64 = 1e-5;

/// Points' zeroth, first and second moments.
#[derive(Clone, Copy, Debug)]
struct Moments {
    n: f64,
    sum: Vec3,
    outer: Mat3,
}

impl Default for Moments {
    fn default() -> Self {
        Self {
            n: 0.0,
            sum: Vec3::zeros(),
            outer: Mat3::zeros(),
        }
    }
}

impl Moments {
    fn add(&mut self, p: &Vec3) {
        self.n += 1.0;
        self.sum += p;
        self.outer += p * p.transpose();
    }

    fn plus(&self, o: &Moments) -> Moments {
        Moments {
            n: self.n + o.n,
            sum: self.sum + o.sum,
            outer: self.outer + o.outer,
        }
    }

    /// Mean and covariance, `None` under `min` points.
    fn mean_cov(&self, min: f64) -> Option<(Vec3, Mat3)> {
        if self.n < min {
            return None;
        }
        let mean = self.sum / self.n;
        Some((mean, self.outer / self.n - mean * mean.transpose()))
    }
}

/// A grid cell's key.
type Cell = [i32; 3];

fn cell_of(p: &Vec3, inv: f64) -> Cell {
    [
        (p.x * inv).floor() as i32,
        (p.y * inv).floor() as i32,
        (p.z * inv).floor() as i32,
    ]
}

/// A cell's plane: a point on it and its normal.
#[derive(Clone, Copy, Debug)]
struct Plane {
    mean: Vec3,
    normal: Vec3,
}

/// The other lidars in one window, as the metrics query them: their points' moments in the
/// cells of two grids (planes at the point-to-plane cell, neighbourhoods at `radius_m`), and
/// the octree of their rays.
///
/// The neighbourhoods are the cells of a grid rather than each point's radius, as CorAl and
/// the map entropy define them: a kd-tree's neighbours cost microseconds a point, and the
/// sensitivity curves score every window some sixty times; a cell's moments are summed once
/// for the others and once per placement for the evaluated lidar, and each cell weighs as
/// many points as it holds, as the per-point means do.
pub struct Surfaces {
    planes: FxHashMap<Cell, Plane>,
    plane_inv: f64,
    cells: FxHashMap<Cell, Moments>,
    cell_inv: f64,
    octree: Octree,
}

impl Surfaces {
    /// From the others' scans (each its sensor's origin and its points, the window's frame,
    /// and whether its rays are cast); `None` without enough of them.
    pub fn new(others: &[(Vec3, Vec<Vec3>, bool)], params: &EvaluateParams) -> Option<Self> {
        let mut octree = Octree::new(&params.free_space);
        let mut points = Vec::new();
        for (origin, pts, cast) in others {
            points.extend(lidarcal_registration::voxel::voxel_downsample(
                pts,
                params.surface_voxel_m,
            ));
            if !cast {
                continue;
            }
            let rays: Vec<[f64; 3]> =
                lidarcal_registration::voxel::voxel_downsample(pts, params.ray_voxel_m)
                    .iter()
                    .map(|p| [p.x, p.y, p.z])
                    .collect();
            octree.insert_scan(
                [origin.x, origin.y, origin.z],
                &rays,
                Some(params.max_range_m),
            );
        }
        let points =
            lidarcal_registration::voxel::voxel_downsample(&points, params.surface_voxel_m);
        if points.len() < MIN_POINTS {
            return None;
        }
        let plane_inv = 1.0 / params.plane_cell_m;
        let mut by_plane_cell: FxHashMap<Cell, Moments> = FxHashMap::default();
        let cell_inv = 1.0 / params.radius_m;
        let mut cells: FxHashMap<Cell, Moments> = FxHashMap::default();
        for p in &points {
            by_plane_cell
                .entry(cell_of(p, plane_inv))
                .or_default()
                .add(p);
            cells.entry(cell_of(p, cell_inv)).or_default().add(p);
        }
        let planes = by_plane_cell
            .into_iter()
            .filter_map(|(c, m)| {
                let (mean, cov) = m.mean_cov(MIN_CELL_POINTS)?;
                let eig = cov.symmetric_eigen();
                let mut order = [0, 1, 2];
                order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
                let (l0, l1) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
                (l1 > 0.0 && l0 < PLANARITY * l1).then(|| {
                    (
                        c,
                        Plane {
                            mean,
                            normal: eig.eigenvectors.column(order[0]).into_owned(),
                        },
                    )
                })
            })
            .collect();
        Some(Self {
            planes,
            plane_inv,
            cells,
            cell_inv,
            octree,
        })
    }
}

/// Differential entropy of a Gaussian with covariance `cov` (floored) [nats].
fn entropy(cov: &Mat3) -> f64 {
    let c = cov + Mat3::identity() * ENTROPY_FLOOR_M2;
    let two_pi_e = 2.0 * std::f64::consts::PI * std::f64::consts::E;
    0.5 * (two_pi_e.powi(3) * c.determinant().max(f64::MIN_POSITIVE)).ln()
}

/// The metrics of the evaluated lidar's points `mine` (the window's frame, placed as the
/// evaluation asks), each with its sensor's origin there, against `surfaces`.
pub fn lidar_metrics(
    mine: &[(Vec3, Vec3)],
    surfaces: &Surfaces,
    params: &EvaluateParams,
) -> Values {
    let mut out = Values::default();
    let (mut sum, mut n) = (0.0, 0usize);
    let (mut free, mut observed) = (0usize, 0usize);
    let c2 = params.truncation_m * params.truncation_m;
    let mut my_cells: FxHashMap<Cell, Moments> = FxHashMap::default();
    let back = OCCLUSION_CELLS * surfaces.octree.resolution();
    for (origin, p) in mine {
        if let Some(plane) = surfaces.planes.get(&cell_of(p, surfaces.plane_inv)) {
            let d = plane.normal.dot(&(p - plane.mean));
            sum += (d * d).min(c2);
            n += 1;
        }
        // Free space both ways: the point in a cell the others' rays passed through, or the
        // point's own ray passing, just before it, through a cell the others saw occupied (it
        // lies behind their surface). The first alone rewards a lidar pushed into a wall.
        let before = p + (origin - p).normalize() * back;
        let at = surfaces.octree.occupancy_at([p.x, p.y, p.z]);
        let ahead = surfaces.octree.occupancy_at([before.x, before.y, before.z]);
        match (at, ahead) {
            (Occupancy::Free, _) | (Occupancy::Unknown, Occupancy::Occupied) => {
                free += 1;
                observed += 1;
            }
            (Occupancy::Occupied, _) | (Occupancy::Unknown, Occupancy::Free) => observed += 1,
            (Occupancy::Unknown, Occupancy::Unknown) => {}
        }
        my_cells
            .entry(cell_of(p, surfaces.cell_inv))
            .or_default()
            .add(p);
    }
    if n >= MIN_POINTS {
        out.0[Metric::PointToPlane as usize] = Some((sum / n as f64).sqrt());
    }
    if observed >= MIN_POINTS {
        out.0[Metric::FreeSpace as usize] = Some(free as f64 / observed as f64);
    }
    // CorAl, the entropy and the plane variance over the cells both lidars' points share,
    // each cell weighing its points.
    let (mut coral, mut ent, mut var, mut weight, mut shared) = (0.0, 0.0, 0.0, 0.0, 0usize);
    for (c, mine) in &my_cells {
        let Some(theirs) = surfaces.cells.get(c) else {
            continue;
        };
        let joint = mine.plus(theirs);
        let (Some((_, cj)), Some((_, cm)), Some((_, ct))) = (
            joint.mean_cov(MIN_CELL_POINTS),
            mine.mean_cov(MIN_SIDE_POINTS),
            theirs.mean_cov(MIN_SIDE_POINTS),
        ) else {
            continue;
        };
        let hj = entropy(&cj);
        coral += joint.n * hj - mine.n * entropy(&cm) - theirs.n * entropy(&ct);
        ent += joint.n * hj;
        var += joint.n * cj.symmetric_eigen().eigenvalues.min();
        weight += joint.n;
        shared += 1;
    }
    if shared >= MIN_POINTS {
        out.0[Metric::Coral as usize] = Some(coral / weight);
        out.0[Metric::Entropy as usize] = Some(ent / weight);
        out.0[Metric::PlaneVariance as usize] = Some(var / weight);
    }
    out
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
            true,
        )];
        let good = lidarcal_registration::voxel::voxel_downsample(
            &room(30_000, &mut rng, Vec3::zeros()),
            params.voxel_m,
        );
        let bad: Vec<Vec3> = good
            .iter()
            .map(|p| p + Vec3::new(0.03, -0.03, 0.0))
            .collect();
        let s = Surfaces::new(&others, &params).expect("overlap");
        let origin = Vec3::new(0.3, 0.2, 0.5);
        let with = |v: &[Vec3]| v.iter().map(|p| (origin, *p)).collect::<Vec<_>>();
        let (a, b) = (
            lidar_metrics(&with(&good), &s, &params),
            lidar_metrics(&with(&bad), &s, &params),
        );
        for m in Metric::ALL {
            let (va, vb) = (a.get(m).unwrap(), b.get(m).unwrap());
            assert!(va < vb, "{}: aligned {va} against shifted {vb}", m.name());
        }
        assert!(a.get(Metric::PointToPlane).unwrap() < 0.01);
        assert!(a.get(Metric::FreeSpace).unwrap() < 0.05, "{a:?}");
    }
}
