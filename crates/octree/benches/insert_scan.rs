//! One real HDL-64E scan (`../shared/data/mulls_kitti_like`) into an empty tree at 0.1 m with
//! rays to 50 m. The ratio to OctoMap's own insertion on the same scan is measured by
//! `bench/octree_vs_octomap.sh`, both in one run.

use criterion::{criterion_group, criterion_main, Criterion};
use lidarcal_octree::{OccupancyParams, Octree};

fn insert(c: &mut Criterion) {
    let Some(dir) = lidarcal_testdata::dataset("mulls_kitti_like/bin_xyzi") else {
        return;
    };
    let (cloud, _) = lidarcal_io::pointcloud::read_scan(&dir.join("000000.bin")).expect("scan");
    let pts: Vec<[f64; 3]> = cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let params = OccupancyParams::default();
    let mut g = c.benchmark_group("octree");
    g.sample_size(10);
    g.bench_function("insert_hdl64_scan_0.1m_50m", |b| {
        b.iter(|| {
            let mut t = Octree::new(&params);
            t.insert_scan([0.0; 3], &pts, Some(50.0));
            t
        })
    });
    g.finish();
}

criterion_group!(benches, insert);
criterion_main!(benches);
