//! Voxel-grid downsampling: one point per occupied voxel (the first one seen, as KISS-ICP
//! does: cheaper than a centroid and keeps a real measurement).

use lidarcal_core::Vec3;
use rustc_hash::FxHashMap;

/// `floor` without a libm call (the baseline x86-64 target has no rounding instruction):
/// truncate, then step down for negative non-integers. Exact for |x| < 2^52.
#[inline]
pub fn fast_floor(x: f64) -> i64 {
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

/// Integer voxel coordinates of `p` for voxels of `size_m`.
#[inline]
pub fn voxel_of(p: &Vec3, size_m: f64) -> [i32; 3] {
    let inv = 1.0 / size_m;
    [
        fast_floor(p.x * inv) as i32,
        fast_floor(p.y * inv) as i32,
        fast_floor(p.z * inv) as i32,
    ]
}

/// The first point of every occupied voxel of `size_m`, in input order.
pub fn voxel_downsample(points: &[Vec3], size_m: f64) -> Vec<Vec3> {
    let mut seen: FxHashMap<[i32; 3], ()> = FxHashMap::default();
    seen.reserve(points.len() / 4);
    let mut out = Vec::with_capacity(points.len() / 4);
    for p in points {
        if seen.insert(voxel_of(p, size_m), ()).is_none() {
            out.push(*p);
        }
    }
    out
}

/// A voxel key packed into one integer (21 bits per axis, +-1M voxels), so that hashing is a
/// single multiply.
#[inline]
pub fn packed_key(p: &Vec3, inv_size: f64) -> u64 {
    let f = |v: f64| ((fast_floor(v * inv_size)) & 0x1f_ffff) as u64;
    f(p.x) | (f(p.y) << 21) | (f(p.z) << 42)
}

/// Entries of [`Slots`]' direct-mapped cache of recent voxels.
const RECENT: usize = 128;

/// The slot of each voxel key met in a downsampling, in order of first sight. A sweep's
/// points revisit a few voxels again and again (one firing's beams lie in different voxels,
/// but each beam's next firing mostly in the same one as its last), so a small cache of
/// recent keys in front of the hash map answers most lookups: on simulated VLP-16 sweeps,
/// ordered by firing, the last key alone matched few of them.
struct Slots {
    map: FxHashMap<u64, u32>,
    /// (key, slot); the key `u64::MAX`, which [`packed_key`] never gives (its top bit is
    /// always clear), marks an empty entry.
    recent: [(u64, u32); RECENT],
    len: u32,
}

impl Slots {
    fn with_capacity(n: usize) -> Self {
        let mut map = FxHashMap::default();
        map.reserve(n);
        Self {
            map,
            recent: [(u64::MAX, 0); RECENT],
            len: 0,
        }
    }

    /// The slot of `key`, and whether it is new (the next slot, `len` before the call).
    #[inline]
    fn slot(&mut self, key: u64) -> (u32, bool) {
        let h = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 57) as usize % RECENT;
        if self.recent[h].0 == key {
            return (self.recent[h].1, false);
        }
        let next = self.len;
        let s = *self.map.entry(key).or_insert(next);
        self.recent[h] = (key, s);
        if s == next {
            self.len += 1;
        }
        (s, s == next)
    }
}

/// The centroid of the points of every occupied voxel of `size_m` (small_gicp's
/// downsampling: smoother local geometry, better covariances for GICP).
pub fn voxel_downsample_centroid(points: &[Vec3], size_m: f64) -> Vec<Vec3> {
    voxel_downsample_centroid_filtered(points, size_m, |_| true)
}

/// [`voxel_downsample_centroid`] of the points for which `keep` holds.
pub fn voxel_downsample_centroid_filtered(
    points: &[Vec3],
    size_m: f64,
    keep: impl Fn(&Vec3) -> bool,
) -> Vec<Vec3> {
    let inv = 1.0 / size_m;
    let mut slots = Slots::with_capacity(points.len() / 4);
    let mut sums: Vec<(Vec3, u32)> = Vec::with_capacity(points.len() / 4);
    for p in points {
        if !keep(p) {
            continue;
        }
        let (s, new) = slots.slot(packed_key(p, inv));
        if new {
            sums.push((Vec3::zeros(), 0));
        }
        let e = &mut sums[s as usize];
        e.0 += p;
        e.1 += 1;
    }
    sums.into_iter().map(|(s, n)| s / n as f64).collect()
}

/// A sweep downsampled before deskewing: per voxel of `size_m` and slice of the sweep's time,
/// the centroid of the points and their mean time, so that deskewing each centroid at its
/// time stands for deskewing its points (the deskew transform is smooth in time, and a voxel's
/// points are scanned within a millisecond or two except at the sweep's seam, which the time
/// slices split). Deskewing a few thousand centroids instead of the whole sweep lets a sweep
/// be downsampled once and deskewed again cheaply with a better motion.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimedCentroids {
    /// Centroids (sensor frame, not deskewed) [m].
    pub points: Vec<Vec3>,
    /// Mean per-point time of each centroid [s].
    pub times_s: Vec<f64>,
    /// Points skipped because their time was not finite.
    pub untimed: usize,
}

/// Time slices of a sweep in [`voxel_downsample_timed`]: a voxel's points more than 1/16 of
/// the sweep apart (the seam, where the sweep's first and last points meet) are not mixed.
pub const TIME_SLICES: u32 = 16;

/// [`TimedCentroids`] of the points for which `keep` holds, their times from `t0_s` over a
/// sweep of `span_s`.
pub fn voxel_downsample_timed(
    points: &[Vec3],
    times_s: &[f64],
    size_m: f64,
    (t0_s, span_s): (f64, f64),
    keep: impl Fn(&Vec3) -> bool,
) -> TimedCentroids {
    let inv = 1.0 / size_m;
    let slices_per_s = TIME_SLICES as f64 / span_s;
    let slice_of = |t: f64| {
        if span_s > 0.0 {
            (((t - t0_s) * slices_per_s) as i64).clamp(0, TIME_SLICES as i64 - 1) as u64
        } else {
            0
        }
    };
    // One integer key: the time slice (4 bits) xor'ed into the top of the packed voxel's z
    // field, which it could only confuse with a voxel 2^17 voxels away (tens of kilometres).
    const _: () = assert!(TIME_SLICES <= 16);
    let mut slots = Slots::with_capacity(points.len() / 4);
    let mut sums: Vec<(Vec3, f64, u32)> = Vec::with_capacity(points.len() / 4);
    let mut untimed = 0;
    for (p, &t) in points.iter().zip(times_s) {
        if !keep(p) {
            continue;
        }
        if !t.is_finite() {
            untimed += 1;
            continue;
        }
        let (s, new) = slots.slot(packed_key(p, inv) ^ (slice_of(t) << 59));
        if new {
            sums.push((Vec3::zeros(), 0.0, 0));
        }
        let e = &mut sums[s as usize];
        e.0 += p;
        e.1 += t;
        e.2 += 1;
    }
    let (points, times_s) = sums
        .into_iter()
        .map(|(s, t, n)| (s / n as f64, t / n as f64))
        .unzip();
    TimedCentroids {
        points,
        times_s,
        untimed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timed_centroids_keep_the_seam_apart_and_average_times() {
        // Two points of one voxel at nearly the same time, and one at the sweep's far end.
        let p = [
            Vec3::new(0.1, 0.1, 0.1),
            Vec3::new(0.2, 0.1, 0.1),
            Vec3::new(0.15, 0.2, 0.1),
            Vec3::new(5.0, 0.0, 0.0),
        ];
        let t = [0.001, 0.003, 0.099, f64::NAN];
        let out = voxel_downsample_timed(&p, &t, 1.0, (0.0, 0.1), |_| true);
        assert_eq!(out.points.len(), 2);
        assert_eq!(out.untimed, 1);
        assert!((out.points[0] - Vec3::new(0.15, 0.1, 0.1)).norm() < 1e-12);
        assert!((out.times_s[0] - 0.002).abs() < 1e-12);
        assert!((out.times_s[1] - 0.099).abs() < 1e-12);
    }

    #[test]
    fn fast_floor_matches_floor() {
        for x in [
            -2.5,
            -2.0,
            -0.5,
            -1e-12,
            0.0,
            1e-12,
            0.5,
            2.0,
            2.5,
            1e9 + 0.5,
            -1e9 - 0.5,
        ] {
            assert_eq!(fast_floor(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn one_point_per_voxel() {
        let pts = vec![
            Vec3::new(0.1, 0.1, 0.1),
            Vec3::new(0.2, 0.2, 0.2),
            Vec3::new(1.1, 0.0, 0.0),
            Vec3::new(-0.1, 0.0, 0.0),
        ];
        let d = voxel_downsample(&pts, 1.0);
        assert_eq!(d, vec![pts[0], pts[2], pts[3]]);
    }
}
