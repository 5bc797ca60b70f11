//! The odometry's cost per scan, by stage, on simulated VLP-16 tunnel sweeps written as the
//! simulator writes them (binary PCD with x y z intensity t ring): reading one file (every
//! channel, and the geometry alone as the odometry reads it), its
//! timed downsampling, and the whole `odometry_of_folder` over 100 scans (both passes, one
//! thread for the sums, as when two lidars run side by side).
//!
//! `cargo bench -p lidarcal-pipeline --bench odometry_scan`

use criterion::{criterion_group, criterion_main, Criterion};
use lidarcal_io::pointcloud::{read_scan, read_scan_channels, ScanChannels};
use lidarcal_odometry::{Odometry, OdometryParams};
use lidarcal_pipeline::odometry::odometry_of_folder;
use lidarcal_pipeline::progress::Silent;
use lidarcal_pipeline::simulate::{self, SimConfig};
use std::hint::black_box;

const SIM: &str = r#"seed = 7
duration_s = 10.0
profile = "legged"
world = "tunnel"
speed_mps = 1.0

[[lidar]]
name = "lidar_a"
model = "vlp16"
rate_hz = 10.0
translation_m = [0.2, 0.0, 0.75]
rotation_xyzw = [0.0, 0.0, 0.0, 1.0]
range_noise_m = 0.01
dropout = 0.0
max_range_m = 100.0
clock_offset_s = 0.0
motion_distortion = true
"#;

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let config: SimConfig = toml::from_str(SIM).expect("the bench's simulator config");
    simulate::run(&config, dir.path()).expect("the simulation");
    let scans = dir.path().join("lidar_a");
    let first = scans.join("000050.pcd");
    let params = OdometryParams {
        parallel: false,
        ..OdometryParams::default()
    };
    let (cloud, _) = read_scan(&first).expect("a simulated scan");
    eprintln!("{} points per scan", cloud.len());

    let mut g = c.benchmark_group("odometry_scan");
    g.bench_function("read_pcd_vlp16", |b| {
        b.iter(|| black_box(read_scan(&first).map(|(c, _)| c.len())))
    });
    g.bench_function("read_pcd_vlp16_geometry", |b| {
        b.iter(|| {
            black_box(read_scan_channels(&first, ScanChannels::GEOMETRY).map(|(c, _)| c.len()))
        })
    });
    g.bench_function("timed_downsample_vlp16", |b| {
        b.iter(|| black_box(Odometry::timed(&params, &cloud).map(|t| t.centroids.points.len())))
    });
    g.sample_size(10);
    g.bench_function("odometry_of_folder_100_scans", |b| {
        b.iter(|| {
            black_box(
                odometry_of_folder(&scans, None, &params, &mut Silent)
                    .map(|o| o.trajectory.poses.len()),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
