//! Development aid: odometry on mulls_kitti_like, per-frame time and motions.
use lidarcal_io::pointcloud::read_scan;
use lidarcal_odometry::{Odometry, OdometryParams};
fn main() {
    let dir = std::path::Path::new(
        &std::env::args()
            .nth(2)
            .unwrap_or("../shared/data/mulls_kitti_like/bin_xyzi".into()),
    )
    .to_path_buf();
    let files: Vec<_> = {
        let mut f: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        f.sort();
        f
    };
    let t0 = std::time::Instant::now();
    let k: usize = std::env::args().nth(1).map_or(10, |a| a.parse().unwrap());
    let mut odo = Odometry::new(OdometryParams {
        k_neighbors: k,
        ..Default::default()
    });
    let mut times = vec![];
    let mut mats: Vec<String> = vec![];
    for (k, file) in files.iter().enumerate() {
        let t = std::time::Instant::now();
        let (cloud, _) = read_scan(file).unwrap();
        let r = odo.process(&cloud).unwrap();
        let dt = t.elapsed().as_secs_f64() * 1e3;
        times.push(dt);
        let m = r.motion;
        if k > 0 {
            let h = m.to_homogeneous();
            mats.push(format!(
                "[{}]",
                (0..4)
                    .map(|i| format!(
                        "[{}]",
                        (0..4)
                            .map(|j| h[(i, j)].to_string())
                            .collect::<Vec<_>>()
                            .join(",")
                    ))
                    .collect::<Vec<_>>()
                    .join(",")
            ));
        }
        let rv = lidarcal_core::so3::log(&m.rotation);
        println!(
            "{k}: {:.1} ms it {} pts {} corr {} conv {} t [{:.4} {:.4} {:.4}] r [{:.5} {:.5} {:.5}]",
            dt, r.iterations,
            r.points,
            r.correspondences,
            r.converged,
            m.translation.vector.x,
            m.translation.vector.y,
            m.translation.vector.z,
            rv.x,
            rv.y,
            rv.z
        );
    }
    std::fs::write("/tmp/ours.json", format!("[{}]", mats.join(","))).unwrap();
    times.sort_by(f64::total_cmp);
    println!(
        "median {:.1} ms, total {:.1} ms",
        times[times.len() / 2],
        t0.elapsed().as_secs_f64() * 1e3
    );
}
