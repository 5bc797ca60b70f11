//! Development aid: time the stages of one frame.
use lidarcal_io::pointcloud::read_scan;
use lidarcal_registration::{covariances, index::KdIndex, voxel::voxel_downsample_centroid};
use std::time::Instant;
fn main() {
    let p = std::path::Path::new("../shared/data/mulls_kitti_like/bin_xyzi/000003.bin");
    for _ in 0..3 {
        let t = Instant::now();
        let (c, _) = read_scan(p).unwrap();
        let t1 = t.elapsed();
        let pts: Vec<_> = c
            .points
            .iter()
            .filter(|q| (4.0..=10000.0).contains(&q.norm_squared()))
            .copied()
            .collect();
        let t2 = t.elapsed();
        let d = voxel_downsample_centroid(&pts, 0.5);
        let t3 = t.elapsed();
        let idx = KdIndex::new(&d);
        let t4 = t.elapsed();
        let (covs, _) = covariances::estimate(&d, &idx, 10);
        let t5 = t.elapsed();
        println!(
            "read {:?} filter {:?} voxel {:?} kd {:?} cov {:?} ({} pts, {})",
            t1,
            t2 - t1,
            t3 - t2,
            t4 - t3,
            t5 - t4,
            d.len(),
            covs.len()
        );
    }
}
