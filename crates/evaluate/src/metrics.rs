//! The consistency of one lidar's points with the other lidars' in one window, without
//! ground truth: how far they lie from the others' surfaces, how many fall where the others'
//! rays saw free space, and what merging them does to the local map's entropy (CorAl,
//! Adolfsson et al. 2021, "CorAl: Introspection for robust radar and lidar perception in
//! diverse environments using differential entropy"; mean map entropy, Droeschel and
//! Behnke's MME as used by Razlaw et al. 2015) and to its planes' thickness.

use crate::params::EvaluateParams;
use lidarcal_core::{Mat3, Vec3};
use lidarcal_octree::{Occupancy, Octree};
use rustc_hash::{FxHashMap, FxHashSet};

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
/// surface it would lie behind [cells]: one cell, so that a point pushed behind their surface
/// counts as soon as it leaves the surface's cells, as one pushed in front of it does (it
/// enters a cell their rays passed through). With 1.5 cells a point up to half a cell behind
/// went uncounted, and the share favoured every lidar pushed a few millimetres away from the
/// others' sensors (legged tunnel runs: the truth beaten by a 1 cm push along x with a
/// confidence of 97%).
const OCCLUSION_CELLS: f64 = 1.0;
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
    /// The others' rays, each octree's grid shifted by its offset (added to every point
    /// before it is inserted or queried).
    octrees: Vec<Rays>,
}

/// The others' rays on one grid, and the cells their points hold.
///
/// A cell that holds any of the others' points in the window is their surface, whatever the
/// rays of their other scans say: OctoMap's insertion keeps a cell hit by one scan from being
/// freed by that scan's rays, but the next scan's rays, grazing the floor or a wall on their
/// way farther, free it, and a lidar's points on that surface would conflict where they lie,
/// less so when pushed behind it (the hall's floor: the truth beaten by a 1 cm push down with
/// a confidence of 98%).
struct Rays {
    shift: Vec3,
    octree: Octree,
    held: FxHashSet<Cell>,
}

impl Rays {
    /// The state of the cell holding `p` (the window's frame, unshifted).
    fn state(&self, p: &Vec3) -> Occupancy {
        let q = p + self.shift;
        let inv = 1.0 / self.octree.resolution();
        if self.held.contains(&cell_of(&q, inv)) {
            return Occupancy::Occupied;
        }
        self.octree.occupancy_at([q.x, q.y, q.z])
    }
}

/// The grid shift of phase `i` [cells]: the additive recurrence of the plastic number
/// (Roberts' R3 sequence), whose first few points spread over the cube more evenly than
/// independent draws; the same for every run, so that a comparison is repeatable.
fn phase(i: usize) -> Vec3 {
    const G: f64 = 1.220_744_084_605_759_5;
    let alpha = Vec3::new(1.0 / G, 1.0 / (G * G), 1.0 / (G * G * G));
    (Vec3::repeat(0.5) + alpha * i as f64).map(|v| v.fract())
}

impl Surfaces {
    /// From the others' scans (each its sensor's origin and its points, the window's frame,
    /// and whether its rays are cast); `None` without enough of them.
    /// The octrees' grids are shifted by the phases from `first_phase` on (a window's index
    /// times `params.free_space_phases`: each window samples phases of its own).
    pub fn new(
        others: &[(Vec3, Vec<Vec3>, bool)],
        params: &EvaluateParams,
        first_phase: usize,
    ) -> Option<Self> {
        let resolution = params.free_space.resolution_m;
        let mut octrees: Vec<Rays> = (0..params.free_space_phases.max(1))
            .map(|i| Rays {
                shift: phase(first_phase + i) * resolution,
                octree: Octree::new(&params.free_space),
                held: FxHashSet::default(),
            })
            .collect();
        let mut points = Vec::new();
        for (origin, pts, cast) in others {
            points.extend(lidarcal_registration::voxel::voxel_downsample(
                pts,
                params.surface_voxel_m,
            ));
            if !cast {
                continue;
            }
            let ends = lidarcal_registration::voxel::voxel_downsample(pts, params.ray_voxel_m);
            for r in &mut octrees {
                let rays: Vec<[f64; 3]> = ends
                    .iter()
                    .map(|p| p + r.shift)
                    .map(|p| [p.x, p.y, p.z])
                    .collect();
                let o = origin + r.shift;
                r.octree
                    .insert_scan([o.x, o.y, o.z], &rays, Some(params.max_range_m));
            }
        }
        let points =
            lidarcal_registration::voxel::voxel_downsample(&points, params.surface_voxel_m);
        for r in &mut octrees {
            let inv = 1.0 / resolution;
            r.held = points
                .iter()
                .map(|p| cell_of(&(p + r.shift), inv))
                .collect();
        }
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
            octrees,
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
    let (mut free, mut observed) = (0.0, 0.0);
    let c2 = params.truncation_m * params.truncation_m;
    let mut my_cells: FxHashMap<Cell, Moments> = FxHashMap::default();
    let back = OCCLUSION_CELLS * surfaces.octrees[0].octree.resolution();
    let share = 1.0 / surfaces.octrees.len() as f64;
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
        for rays in &surfaces.octrees {
            match (rays.state(p), rays.state(&before)) {
                (Occupancy::Free, _) | (Occupancy::Unknown, Occupancy::Occupied) => {
                    free += share;
                    observed += share;
                }
                (Occupancy::Occupied, _) | (Occupancy::Unknown, Occupancy::Free) => {
                    observed += share
                }
                (Occupancy::Unknown, Occupancy::Unknown) => {}
            }
        }
        my_cells
            .entry(cell_of(p, surfaces.cell_inv))
            .or_default()
            .add(p);
    }
    if n >= MIN_POINTS {
        out.0[Metric::PointToPlane as usize] = Some((sum / n as f64).sqrt());
    }
    if observed >= MIN_POINTS as f64 {
        out.0[Metric::FreeSpace as usize] = Some(free / observed);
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
        let s = Surfaces::new(&others, &params, 0).expect("overlap");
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

    /// A lidar pushed 4 cm behind the others' walls conflicts about as much as one pushed
    /// 4 cm in front of them (averaged over grid shifts): the share has no side it favours.
    #[test]
    fn pushed_behind_a_wall_counts_as_pushed_in_front_of_it() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let params = EvaluateParams {
            free_space_phases: 8,
            ..EvaluateParams::default()
        };
        let origin = Vec3::new(0.3, 0.2, 0.5);
        let others = vec![(origin, room(100_000, &mut rng, Vec3::zeros()), true)];
        let good = lidarcal_registration::voxel::voxel_downsample(
            &room(30_000, &mut rng, Vec3::zeros()),
            params.voxel_m,
        );
        // Along each wall's normal, away from the room's middle (behind) or towards it.
        let pushed = |by: f64| -> Vec<(Vec3, Vec3)> {
            good.iter()
                .map(|p| {
                    let mut q = *p;
                    if p.x.abs() > 3.5 {
                        q.x += by * p.x.signum();
                    } else {
                        q.y += by * p.y.signum();
                    }
                    (origin, q)
                })
                .collect()
        };
        let s = Surfaces::new(&others, &params, 0).expect("overlap");
        let share = |by: f64| {
            lidar_metrics(&pushed(by), &s, &params)
                .get(Metric::FreeSpace)
                .unwrap()
        };
        let (aligned, behind, in_front) = (share(0.0), share(0.04), share(-0.04));
        assert!(behind > aligned + 0.1, "{aligned} {behind} {in_front}");
        assert!(in_front > aligned + 0.1, "{aligned} {behind} {in_front}");
        let ratio = behind / in_front;
        assert!((0.6..1.6).contains(&ratio), "{aligned} {behind} {in_front}");
    }

    /// Four of the others' scans of a floor from afar, each seeing the next metre of it: the
    /// rays of each, grazing the floor on their way, pass through the cells the nearer scans'
    /// points hold (three misses against one hit: free in OctoMap's model). A lidar whose
    /// points lie on that floor does not conflict there.
    #[test]
    fn grazing_rays_do_not_free_the_others_surface() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let params = EvaluateParams::default();
        let floor = |x: (f64, f64), n: usize, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<Vec3> {
            (0..n)
                .map(|_| {
                    let (px, py) = (rng.gen_range(x.0..x.1), rng.gen_range(-1.0..1.0));
                    Vec3::new(px, py, 0.013 + rng.gen_range(-0.005..0.005))
                })
                .collect()
        };
        let origin = Vec3::new(-20.0, 0.0, 0.3);
        let others: Vec<(Vec3, Vec<Vec3>, bool)> = (0..4)
            .map(|k| {
                (
                    origin,
                    floor((k as f64, k as f64 + 1.0), 4000, &mut rng),
                    true,
                )
            })
            .collect();
        let s = Surfaces::new(&others, &params, 0).expect("overlap");
        let mine: Vec<(Vec3, Vec3)> = floor((0.0, 3.0), 3000, &mut rng)
            .into_iter()
            .map(|p| (origin, p))
            .collect();
        let share = lidar_metrics(&mine, &s, &params)
            .get(Metric::FreeSpace)
            .unwrap();
        assert!(share < 0.05, "{share}");
    }
}
