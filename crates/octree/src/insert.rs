//! A scan into the tree, as OctoMap's `insertPointCloud` updates it: every cell a ray passes
//! through before its end is missed once, every end's cell hit once (a cell both missed and
//! hit in one scan is hit only), a ray longer than the maximum range cut there and its end
//! not hit.
//!
//! The cells are gathered in a bit set over the scan's box of keys, the rays cast side by
//! side (a set bit is set again harmlessly, so threads need no lock), and applied to the tree
//! in the box's order, each key resuming the previous key's path where the two part. OctoMap
//! gathers them in a hash set, one insertion per cell of every ray; a box too large for the
//! bit set (over `DENSE_LIMIT_BITS`) falls back to a hash set here too.

use crate::key::{key_of, Key};
use crate::ray::{for_each_ray_key, walk_ray, RayVisitor};
use crate::tree::Cursor;
use crate::Octree;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Largest box of keys gathered in a dense bit set: 2^31 cells, 256 MB (a 50 m scan at 0.1 m
/// with 20 m of height spans 2 * 10^8).
const DENSE_LIMIT_BITS: u64 = 1 << 31;

/// Rays cast per task.
const RAYS_PER_TASK: usize = 2048;

/// What one scan's insertion did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InsertStats {
    /// Rays cast.
    pub rays: usize,
    /// Points left out: not finite, or outside the tree (with the origin outside, all).
    pub skipped: usize,
    /// Cells updated as missed.
    pub missed_cells: usize,
    /// Cells updated as hit.
    pub hit_cells: usize,
}

/// One ray's end: where it stops and whether its cell is hit.
#[derive(Clone, Copy)]
struct RayEnd {
    end: [f64; 3],
    hit: bool,
}

impl Octree {
    /// Insert one scan: `points` in the tree's frame, cast from `origin`; points farther
    /// than `max_range_m` (when given) free the cells up to that range and hit none.
    pub fn insert_scan(
        &mut self,
        origin: [f64; 3],
        points: &[[f64; 3]],
        max_range_m: Option<f64>,
    ) -> InsertStats {
        let inv = 1.0 / self.resolution();
        let mut stats = InsertStats::default();
        let Some(origin_key) = key_of(origin, inv) else {
            stats.skipped = points.len();
            return stats;
        };
        let mut ends = Vec::with_capacity(points.len());
        let (mut lo, mut hi) = (origin_key, origin_key);
        for p in points {
            let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if !r.is_finite() {
                stats.skipped += 1;
                continue;
            }
            let e = match max_range_m {
                Some(m) if r > m => RayEnd {
                    end: [
                        origin[0] + d[0] / r * m,
                        origin[1] + d[1] / r * m,
                        origin[2] + d[2] / r * m,
                    ],
                    hit: false,
                },
                _ => RayEnd { end: *p, hit: true },
            };
            let Some(k) = key_of(e.end, inv) else {
                stats.skipped += 1;
                continue;
            };
            for i in 0..3 {
                lo[i] = lo[i].min(k[i]);
                hi[i] = hi[i].max(k[i]);
            }
            ends.push(e);
        }
        stats.rays = ends.len();
        if ends.is_empty() {
            return stats;
        }
        let grid = KeyBox::new(
            lo.map(|k| k.saturating_sub(1)),
            hi.map(|k| k.saturating_add(1)),
        );
        let model = self.model();
        if grid.cells() <= DENSE_LIMIT_BITS {
            let (free, occupied) = self.cast_dense(origin, &ends, &grid);
            // Each brick to the part holding it, in the box's order; the parts side by side.
            let mut bricks: Vec<Vec<(Key, u64, u64)>> = vec![Vec::new(); 8];
            for (w, (f, o)) in free.iter().zip(&occupied).enumerate() {
                let missed = f & !o;
                if missed | o == 0 {
                    continue;
                }
                stats.missed_cells += missed.count_ones() as usize;
                stats.hit_cells += o.count_ones() as usize;
                let lo = grid.key(w as u64, 0);
                bricks[Octree::part_of(lo)].push((lo, missed, *o));
            }
            self.parts_mut()
                .par_iter_mut()
                .zip(bricks)
                .for_each(|(part, bricks)| {
                    let mut cursor = Cursor::new();
                    for (lo, missed, hit) in bricks {
                        part.update_brick(lo, missed, hit, &mut cursor);
                    }
                    part.finish();
                });
        } else {
            let (missed, hit) = self.gather_sparse(origin, &ends);
            stats.missed_cells = missed.len();
            stats.hit_cells = hit.len();
            let mut cursors = vec![Cursor::new(); 8];
            for k in missed {
                self.update_key(k, model.miss, &mut cursors);
            }
            let mut cursors = vec![Cursor::new(); 8];
            for k in hit {
                self.update_key(k, model.hit, &mut cursors);
            }
            self.finish();
        }
        stats
    }

    /// Missed and hit cells through bit sets over `grid`, in the box's order.
    #[cfg(test)]
    fn gather_dense(
        &self,
        origin: [f64; 3],
        ends: &[RayEnd],
        grid: &KeyBox,
    ) -> (Vec<Key>, Vec<Key>) {
        let (free, occupied) = self.cast_dense(origin, ends, grid);
        let mut missed = Vec::new();
        let mut hit = Vec::new();
        for (w, (f, o)) in free.iter().zip(&occupied).enumerate() {
            let mut m = f & !o;
            while m != 0 {
                missed.push(grid.key(w as u64, m.trailing_zeros()));
                m &= m - 1;
            }
            let mut h = *o;
            while h != 0 {
                hit.push(grid.key(w as u64, h.trailing_zeros()));
                h &= h - 1;
            }
        }
        (missed, hit)
    }

    /// Every brick's bits of cells the rays pass through and of the ends' cells.
    fn cast_dense(&self, origin: [f64; 3], ends: &[RayEnd], grid: &KeyBox) -> (Vec<u64>, Vec<u64>) {
        let words = grid.words() as usize;
        let free: Vec<AtomicU64> = (0..words).map(|_| AtomicU64::new(0)).collect();
        let resolution = self.resolution();
        let cast = |chunk: &[RayEnd]| {
            let mut walker = BrickWalker::new(grid, &free);
            for e in chunk {
                walk_ray(origin, e.end, resolution, &mut walker);
            }
        };
        if ends.len() > RAYS_PER_TASK {
            ends.par_chunks(RAYS_PER_TASK).for_each(cast);
        } else {
            cast(ends);
        }
        let mut occupied = vec![0u64; words];
        let inv = 1.0 / resolution;
        for e in ends.iter().filter(|e| e.hit) {
            if let Some(k) = key_of(e.end, inv) {
                let (w, b) = grid.index(k);
                occupied[w] |= b;
            }
        }
        (
            free.into_iter().map(AtomicU64::into_inner).collect(),
            occupied,
        )
    }

    /// The same through hash sets, for a box too large for bit sets.
    fn gather_sparse(&self, origin: [f64; 3], ends: &[RayEnd]) -> (Vec<Key>, Vec<Key>) {
        let pack = |k: Key| (u64::from(k[2]) << 32) | (u64::from(k[1]) << 16) | u64::from(k[0]);
        let unpack = |p: u64| [p as u16, (p >> 16) as u16, (p >> 32) as u16];
        let resolution = self.resolution();
        let free = ends
            .par_chunks(RAYS_PER_TASK)
            .map(|chunk| {
                let mut set = rustc_hash::FxHashSet::default();
                for e in chunk {
                    for_each_ray_key(origin, e.end, resolution, |k| {
                        set.insert(pack(k));
                    });
                }
                set
            })
            .reduce(rustc_hash::FxHashSet::default, |mut a, b| {
                a.extend(b);
                a
            });
        let inv = 1.0 / resolution;
        let occupied: rustc_hash::FxHashSet<u64> = ends
            .iter()
            .filter(|e| e.hit)
            .filter_map(|e| key_of(e.end, inv).map(pack))
            .collect();
        let mut missed: Vec<u64> = free.into_iter().filter(|k| !occupied.contains(k)).collect();
        let mut hit: Vec<u64> = occupied.into_iter().collect();
        missed.sort_unstable();
        hit.sort_unstable();
        (
            missed.into_iter().map(unpack).collect(),
            hit.into_iter().map(unpack).collect(),
        )
    }
}

/// A ray's current cell as a word and bit of a [`KeyBox`]'s bit set, moved step by step:
/// a step changes one coordinate's two low bits, and the word only where it crosses into
/// the next brick.
struct BrickWalker<'a> {
    free: &'a [AtomicU64],
    /// Word strides of a brick along x, y, z.
    stride: [isize; 3],
    lo: [u16; 3],
    bricks: [u64; 3],
    /// The current cell's coordinates within its brick (0..4).
    low: [i32; 3],
    word: isize,
}

impl<'a> BrickWalker<'a> {
    fn new(grid: &KeyBox, free: &'a [AtomicU64]) -> Self {
        Self {
            free,
            stride: [
                1,
                grid.bricks[0] as isize,
                (grid.bricks[0] * grid.bricks[1]) as isize,
            ],
            lo: grid.lo,
            bricks: grid.bricks,
            low: [0; 3],
            word: 0,
        }
    }
}

impl RayVisitor for BrickWalker<'_> {
    fn start(&mut self, key: Key) {
        let r = [0, 1, 2].map(|i| i64::from(key[i]) - i64::from(self.lo[i]));
        self.low = r.map(|c| (c & 3) as i32);
        let b = r.map(|c| c >> 2);
        self.word = ((b[2] * self.bricks[1] as i64 + b[1]) * self.bricks[0] as i64 + b[0]) as isize;
    }

    #[inline(always)]
    fn step(&mut self, axis: usize, step: i32) {
        let l = self.low[axis] + step;
        if l & !3 != 0 {
            self.word += self.stride[axis] * step as isize;
        }
        self.low[axis] = l & 3;
    }

    #[inline(always)]
    fn visit(&mut self, _: Key) {
        // A grazing ray's rounding can step a cell outside the ends' box (padded by one
        // cell, so this is only a guard).
        let Some(w) = usize::try_from(self.word)
            .ok()
            .and_then(|w| self.free.get(w))
        else {
            return;
        };
        let b = 1u64 << (self.low[0] | (self.low[1] << 2) | (self.low[2] << 4));
        // Reading first keeps the cells near the origin, which every ray passes, from
        // bouncing between the cores' caches.
        if w.load(Ordering::Relaxed) & b == 0 {
            w.fetch_or(b, Ordering::Relaxed);
        }
    }
}

/// A box of keys in bricks of 4x4x4 cells, one 64-bit word a brick (the bit `x | y << 2 | z
/// << 4` within it), bricks x fastest. A ray's next cells mostly lie in the word it is in, so
/// casting touches a few cache lines where a flat bit set would touch one per cell; a brick
/// aligned on multiples of 4 is one node two levels above the leaves, so the cells come out
/// for the tree in runs under one node.
struct KeyBox {
    /// The lowest corner, a multiple of 4 on every axis.
    lo: [u16; 3],
    /// Bricks along each axis.
    bricks: [u64; 3],
}

impl KeyBox {
    fn new(lo: Key, hi: Key) -> Self {
        let lo = lo.map(|k| k & !3);
        Self {
            lo,
            bricks: [
                u64::from((hi[0] - lo[0]) >> 2) + 1,
                u64::from((hi[1] - lo[1]) >> 2) + 1,
                u64::from((hi[2] - lo[2]) >> 2) + 1,
            ],
        }
    }

    /// Cells in the box (64 a brick).
    fn cells(&self) -> u64 {
        self.words() * 64
    }

    fn words(&self) -> u64 {
        self.bricks[0] * self.bricks[1] * self.bricks[2]
    }

    fn index_of(&self, r: [u64; 3]) -> (usize, u64) {
        let w = ((r[2] >> 2) * self.bricks[1] + (r[1] >> 2)) * self.bricks[0] + (r[0] >> 2);
        let b = (r[0] & 3) | ((r[1] & 3) << 2) | ((r[2] & 3) << 4);
        (w as usize, 1u64 << b)
    }

    fn index(&self, k: Key) -> (usize, u64) {
        self.index_of([0, 1, 2].map(|i| u64::from(k[i] - self.lo[i])))
    }

    /// The key of bit `bit` of word `w`.
    fn key(&self, w: u64, bit: u32) -> Key {
        let bx = w % self.bricks[0];
        let byz = w / self.bricks[0];
        let by = byz % self.bricks[1];
        let bz = byz / self.bricks[1];
        let b = u64::from(bit);
        [
            self.lo[0] + (bx * 4 + (b & 3)) as u16,
            self.lo[1] + (by * 4 + ((b >> 2) & 3)) as u16,
            self.lo[2] + (bz * 4 + ((b >> 4) & 3)) as u16,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Occupancy, OccupancyParams};

    #[test]
    fn a_wall_is_occupied_the_space_before_it_free_and_behind_it_unknown() {
        let mut t = Octree::new(&OccupancyParams::default());
        let mut wall = Vec::new();
        for i in -20..=20 {
            for j in -10..=10 {
                wall.push([5.02, f64::from(i) * 0.05, f64::from(j) * 0.05]);
            }
        }
        let s = t.insert_scan([0.0, 0.0, 0.0], &wall, Some(50.0));
        assert_eq!(s.rays, wall.len());
        assert_eq!(t.occupancy_at([5.02, 0.0, 0.0]), Occupancy::Occupied);
        assert_eq!(t.occupancy_at([2.5, 0.0, 0.0]), Occupancy::Free);
        assert_eq!(t.occupancy_at([6.0, 0.0, 0.0]), Occupancy::Unknown);
        // Beyond the maximum range: free up to it, no hit.
        let mut t2 = Octree::new(&OccupancyParams::default());
        t2.insert_scan([0.0; 3], &[[10.0, 0.0, 0.0]], Some(4.0));
        assert_eq!(t2.occupancy_at([3.5, 0.0, 0.0]), Occupancy::Free);
        assert_eq!(t2.occupancy_at([9.95, 0.0, 0.0]), Occupancy::Unknown);
        assert_eq!(t2.leaf_counts().occupied, 0);
    }

    #[test]
    fn dense_and_sparse_gathering_agree_with_a_set_of_rays_cast_one_by_one() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let origin = [0.3, -0.2, 1.1];
        let pts: Vec<[f64; 3]> = (0..5000)
            .map(|_| {
                [
                    rng.gen_range(-8.0..8.0),
                    rng.gen_range(-8.0..8.0),
                    rng.gen_range(-1.0..3.0),
                ]
            })
            .collect();
        let t = Octree::new(&OccupancyParams::default());
        let inv = 10.0;
        let ends: Vec<RayEnd> = pts.iter().map(|p| RayEnd { end: *p, hit: true }).collect();
        let mut lo = key_of(origin, inv).unwrap();
        let mut hi = lo;
        for p in &pts {
            let k = key_of(*p, inv).unwrap();
            for i in 0..3 {
                lo[i] = lo[i].min(k[i]);
                hi[i] = hi[i].max(k[i]);
            }
        }
        let (dm, dh) = t.gather_dense(origin, &ends, &KeyBox::new(lo, hi));
        let (sm, sh) = t.gather_sparse(origin, &ends);
        let set = |v: &[Key]| v.iter().copied().collect::<std::collections::BTreeSet<_>>();
        assert_eq!(set(&dm), set(&sm));
        assert_eq!(set(&dh), set(&sh));
        let mut reference = std::collections::BTreeSet::new();
        for p in &pts {
            for_each_ray_key(origin, *p, 0.1, |k| {
                reference.insert(k);
            });
        }
        let hits = set(&dh);
        let expected: std::collections::BTreeSet<Key> =
            reference.difference(&hits).copied().collect();
        assert_eq!(set(&dm), expected);
        assert_eq!(dm.len(), set(&dm).len(), "each cell once");
    }

    #[test]
    fn bricks_build_the_same_tree_as_cells_updated_one_by_one() {
        use crate::key::DEPTH;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut by_brick = Octree::new(&OccupancyParams::default());
        let mut by_cell = by_brick.clone();
        for scan in 0..6 {
            let origin = [f64::from(scan) * 0.37, 0.1, 0.4];
            let pts: Vec<[f64; 3]> = (0..3000)
                .map(|_| {
                    let a: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
                    let r: f64 = rng.gen_range(1.0..6.0);
                    [r * a.cos(), r * a.sin(), rng.gen_range(-0.5..1.5)]
                })
                .collect();
            by_brick.insert_scan(origin, &pts, Some(5.0));
            // The same scan cell by cell.
            let ends: Vec<RayEnd> = pts
                .iter()
                .map(|p| {
                    let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
                    let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    if r > 5.0 {
                        RayEnd {
                            end: [0, 1, 2].map(|i| origin[i] + d[i] / r * 5.0),
                            hit: false,
                        }
                    } else {
                        RayEnd { end: *p, hit: true }
                    }
                })
                .collect();
            let (missed, hit) = by_cell.gather_sparse(origin, &ends);
            let m = by_cell.model();
            let mut cursors = vec![Cursor::new(); 8];
            for k in missed {
                by_cell.update_key(k, m.miss, &mut cursors);
            }
            for k in hit {
                by_cell.update_key(k, m.hit, &mut cursors);
            }
            by_cell.finish();
        }
        let mut leaves = 0;
        by_cell.for_each_leaf(|k, d, v| {
            leaves += 1;
            assert_eq!(by_brick.search(k, d), Some(v), "{k:?} at depth {d}");
            assert_eq!(by_brick.search(k, DEPTH), Some(v));
        });
        assert!(leaves > 1000);
        assert_eq!(by_cell.leaf_counts(), by_brick.leaf_counts());
        assert_eq!(by_cell.node_count(), by_brick.node_count());
        for d in 1..=DEPTH {
            assert_eq!(
                by_cell.search([32770, 32769, 32771], d),
                by_brick.search([32770, 32769, 32771], d)
            );
        }
    }

    #[test]
    fn nan_points_and_points_outside_the_tree_are_counted_not_cast() {
        let mut t = Octree::new(&OccupancyParams::default());
        let s = t.insert_scan(
            [0.0; 3],
            &[[f64::NAN, 0.0, 0.0], [1e7, 0.0, 0.0], [1.0, 0.0, 0.0]],
            None,
        );
        assert_eq!((s.rays, s.skipped), (1, 2));
        let s = t.insert_scan([1e7, 0.0, 0.0], &[[1.0, 0.0, 0.0]], None);
        assert_eq!(s.skipped, 1);
    }
}
