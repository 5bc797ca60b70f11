//! The octree's insertion on one real HDL-64E scan, beside OctoMap's (`bench/octree_vs_octomap.sh`
//! runs both in one run and prints the ratio):
//!
//! `octree_bench SCAN.bin RES MAXRANGE REPEATS RAYS_OUT BT_OUT [MORE.bin...]` reads KITTI
//! `.bin` scans (the first is timed, the rest inserted after it, each from its own origin), writes the rays OctoMap's peer inserts,
//! prints the median time of the first scan's insertion over REPEATS fresh trees and the
//! tree's counts, and writes the tree as `.bt`.

use lidarcal_octree::{OccupancyParams, Octree};
use std::io::Write;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 7 {
        eprintln!(
            "usage: octree_bench SCAN.bin RES MAXRANGE REPEATS RAYS_OUT BT_OUT [MORE.bin...]"
        );
        std::process::exit(2);
    }
    let res: f64 = args[2].parse().expect("RES");
    let max_range: f64 = args[3].parse().expect("MAXRANGE");
    let repeats: usize = args[4].parse().expect("REPEATS");
    let mut scans = Vec::new();
    for path in std::iter::once(&args[1]).chain(&args[7..]) {
        let (cloud, _) = lidarcal_io::pointcloud::read_scan(std::path::Path::new(path))
            .expect("a readable scan");
        let pts: Vec<[f64; 3]> = cloud
            .points
            .iter()
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .map(|p| [p.x, p.y, p.z])
            .collect();
        scans.push(pts);
    }
    // The rays as the peer reads them: origin, count, points (f64, little endian).
    let mut rays = std::io::BufWriter::new(std::fs::File::create(&args[5]).expect("RAYS_OUT"));
    for pts in &scans {
        let origin = [0.0, 0.0, 0.0];
        for c in origin {
            rays.write_all(&f64::to_le_bytes(c)).unwrap();
        }
        rays.write_all(&(pts.len() as u64).to_le_bytes()).unwrap();
        for p in pts {
            for c in p {
                rays.write_all(&c.to_le_bytes()).unwrap();
            }
        }
    }
    rays.flush().unwrap();
    let params = OccupancyParams {
        resolution_m: res,
        ..OccupancyParams::default()
    };
    let mut times = Vec::new();
    let mut tree = Octree::new(&params);
    for _ in 0..repeats.max(1) {
        tree = Octree::new(&params);
        let t0 = std::time::Instant::now();
        tree.insert_scan([0.0; 3], &scans[0], Some(max_range));
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        for pts in &scans[1..] {
            tree.insert_scan([0.0; 3], pts, Some(max_range));
        }
    }
    times.sort_by(f64::total_cmp);
    let c = tree.leaf_counts();
    println!(
        "first_scan_ms {:.3} points {} scans {}",
        times[times.len() / 2],
        scans[0].len(),
        scans.len()
    );
    println!(
        "nodes {} leaves {} occupied {} occupied_finest {}",
        tree.node_count(),
        c.leaves,
        c.occupied,
        c.occupied_finest
    );
    let mut out = std::io::BufWriter::new(std::fs::File::create(&args[6]).expect("BT_OUT"));
    tree.write_bt(&mut out).expect("written");
}
