//! lidarcal's octree against OctoMap itself (`bench/setup_octomap.sh` installs Debian's
//! octomap-tools and liboctomap-dev and builds `bench/.octomap/octomap_peer`; `.ci/run` calls
//! it): the `.bt` written here loads in OctoMap's own `convert_octree`, and OctoMap's reader
//! counts the same occupied leaves in it as OctoMap builds from the same rays with its own
//! `insertPointCloud`, within 1%.

use lidarcal_octree::{OccupancyParams, Octree};
use std::io::Write;
use std::path::PathBuf;
use std::process::Command;

fn peer() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench/.octomap/octomap_peer");
    if p.is_file() {
        return Some(p);
    }
    assert!(
        std::env::var_os("LIDARCAL_REQUIRE_PEERS").is_none_or(|v| v != "1"),
        "LIDARCAL_REQUIRE_PEERS=1 but {} is absent: run bench/setup_octomap.sh",
        p.display()
    );
    eprintln!(
        "SKIPPED OctoMap peer: {} absent (run bench/setup_octomap.sh)",
        p.display()
    );
    None
}

/// "key value key value ..." from the peer's counts line.
fn counts(line: &str) -> std::collections::HashMap<String, f64> {
    let w: Vec<&str> = line.split_whitespace().collect();
    w.chunks(2)
        .filter_map(|c| Some((c[0].to_string(), c.get(1)?.parse().ok()?)))
        .collect()
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("the peer runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn octomap_reads_our_tree_and_counts_the_leaves_it_builds_itself() {
    let Some(peer) = peer() else { return };
    let Some(data) = lidarcal_testdata::dataset("mulls_kitti_like/bin_xyzi") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // Three real HDL-64E scans, each cast from its own origin (as if the car had moved).
    let mut scans = Vec::new();
    for (i, name) in ["000000.bin", "000001.bin", "000002.bin"]
        .iter()
        .enumerate()
    {
        let (cloud, _) = lidarcal_io::pointcloud::read_scan(&data.join(name)).unwrap();
        let shift = [0.8 * i as f64, 0.1 * i as f64, 0.0];
        let pts: Vec<[f64; 3]> = cloud
            .points
            .iter()
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .map(|p| [p.x + shift[0], p.y + shift[1], p.z + shift[2]])
            .collect();
        scans.push((shift, pts));
    }
    let rays = dir.path().join("rays.bin");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&rays).unwrap());
    for (o, pts) in &scans {
        for c in o {
            f.write_all(&c.to_le_bytes()).unwrap();
        }
        f.write_all(&(pts.len() as u64).to_le_bytes()).unwrap();
        for p in pts {
            for c in p {
                f.write_all(&c.to_le_bytes()).unwrap();
            }
        }
    }
    f.flush().unwrap();
    drop(f);
    let params = OccupancyParams {
        resolution_m: 0.2,
        ..OccupancyParams::default()
    };
    let mut tree = Octree::new(&params);
    for (o, pts) in &scans {
        tree.insert_scan(*o, pts, Some(30.0));
    }
    let ours = dir.path().join("ours.bt");
    let mut out = std::fs::File::create(&ours).unwrap();
    tree.write_bt(&mut out).unwrap();
    drop(out);

    // OctoMap's own tool loads it.
    let converted = dir.path().join("ours.ot");
    let tool = Command::new("convert_octree")
        .arg(&ours)
        .arg(&converted)
        .output();
    match tool {
        Ok(o) => {
            assert!(
                o.status.success(),
                "convert_octree: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(converted.is_file());
        }
        Err(e) => panic!("OctoMap's convert_octree did not run ({e}): run bench/setup_octomap.sh"),
    }
    let theirs = dir.path().join("theirs.bt");
    let built = run(Command::new(&peer)
        .arg("insert")
        .arg(&rays)
        .args(["0.2", "30", "1"])
        .arg(&theirs));
    let built = counts(built.lines().nth(1).expect("a counts line"));
    // Leaves as the file holds them (OctoMap's writer prunes to maximum likelihood, as ours).
    let written = counts(&run(Command::new(&peer).arg("count").arg(&theirs)));
    let read = counts(&run(Command::new(&peer).arg("count").arg(&ours)));
    let (a, b) = (read["occupied"], written["occupied"]);
    assert!(b > 10_000.0, "{b}");
    assert!(
        (a - b).abs() <= 0.01 * b,
        "occupied leaves: ours read by OctoMap {a}, OctoMap's own {b}"
    );
    let (a, b) = (read["occupied_finest"], built["occupied_finest"]);
    assert!((a - b).abs() <= 0.01 * b, "occupied cells: {a} against {b}");
    let (a, b) = (read["leaves"], written["leaves"]);
    assert!((a - b).abs() <= 0.01 * b, "leaves: {a} against {b}");
    // In memory, before pruning to maximum likelihood, the same leaves as OctoMap's.
    let c = tree.leaf_counts();
    let b = built["occupied"];
    assert!(
        ((c.occupied as f64) - b).abs() <= 0.01 * b,
        "{} against {b}",
        c.occupied
    );
}
