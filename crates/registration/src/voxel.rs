//! Voxel-grid downsampling: one point per occupied voxel (the first one seen, as KISS-ICP
//! does: cheaper than a centroid and keeps a real measurement).

use lidarcal_core::Vec3;
use rustc_hash::FxHashMap;

/// Integer voxel coordinates of `p` for voxels of `size_m`.
#[inline]
pub fn voxel_of(p: &Vec3, size_m: f64) -> [i32; 3] {
    let inv = 1.0 / size_m;
    [
        (p.x * inv).floor() as i32,
        (p.y * inv).floor() as i32,
        (p.z * inv).floor() as i32,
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

/// The centroid of the points of every occupied voxel of `size_m` (small_gicp's
/// downsampling: smoother local geometry, better covariances for GICP).
pub fn voxel_downsample_centroid(points: &[Vec3], size_m: f64) -> Vec<Vec3> {
    let mut cells: FxHashMap<[i32; 3], (Vec3, u32)> = FxHashMap::default();
    cells.reserve(points.len() / 4);
    let mut order = Vec::with_capacity(points.len() / 4);
    for p in points {
        let key = voxel_of(p, size_m);
        let e = cells.entry(key).or_insert_with(|| {
            order.push(key);
            (Vec3::zeros(), 0)
        });
        e.0 += p;
        e.1 += 1;
    }
    order
        .iter()
        .map(|k| cells[k].0 / cells[k].1 as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
