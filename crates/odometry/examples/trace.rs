//! Development aid: per-frame registration diagnostics over a scan folder (PCD with times),
//! with the tunnel voxels: `cargo run --release -p lidarcal-odometry --example trace -- DIR`.
use lidarcal_core::se3;
use lidarcal_io::pointcloud::read_scan;
use lidarcal_odometry::{Odometry, OdometryParams};
fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).expect("scan folder"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "pcd"))
        .collect();
    files.sort();
    let mut odo = Odometry::new(OdometryParams {
        scan_voxel_m: 0.3,
        min_range_m: std::env::var("MINR").map_or(2.0, |v| v.parse().expect("number")),
        coarse_voxel_m: std::env::var("COARSE").map_or(2.0, |v| v.parse().expect("number")),
        map_voxel_m: std::env::var("MAPV").map_or(0.5, |v| v.parse().expect("number")),
        ..Default::default()
    });
    for (k, file) in files.iter().enumerate() {
        let (cloud, _) = read_scan(file).expect("scan");
        let r = odo.process(&cloud).expect("registered");
        let xi = se3::log(&r.motion);
        let sd = r.covariance.diagonal().map(f64::sqrt);
        println!(
            "{k} conv {} it {} pts {} corr {} motion {:.3} {:.3} {:.3} {:.2} {:.2} {:.2} deg std_roll {:.3}",
            r.converged,
            r.iterations,
            r.points,
            r.correspondences,
            xi[0],
            xi[1],
            xi[2],
            xi[3].to_degrees(),
            xi[4].to_degrees(),
            xi[5].to_degrees(),
            sd[3].to_degrees()
        );
    }
}
