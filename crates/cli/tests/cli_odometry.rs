//! `lidarcal odometry` end to end: real scans, the files it writes, and bad input.

mod common;

use common::{lidarcal, s, text};

use lidarcal_core::{PointCloud, Vec3};
use lidarcal_io::pointcloud::kitti_bin::write_kitti_bin;

#[test]
fn odometry_on_real_hdl64_scans_writes_a_plausible_trajectory_and_covariances() {
    let Some(d) = common::data_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (tum, cov) = (dir.path().join("t.tum"), dir.path().join("t.cov"));
    let scans = d.join("mulls_kitti_like/bin_xyzi");
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&scans),
        "--rate",
        "10",
        "--out",
        s(&tum),
        "--cov-out",
        s(&cov),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (traj, _) = lidarcal_io::read_trajectory(&tum, None, None).unwrap();
    assert_eq!(traj.len(), 10);
    for w in traj.poses.windows(2) {
        let m = w[0].world_from_sensor.inverse() * w[1].world_from_sensor;
        // The car drives 0.7-0.86 m per frame (SOURCE.md) and turns gently.
        let t = m.translation.vector.norm();
        assert!(
            (0.6..0.9).contains(&t) && m.rotation.angle() < 1f64.to_radians(),
            "{t} m, {} rad",
            m.rotation.angle()
        );
    }
    let rows = lidarcal_io::covariance::read_covariances(&cov).unwrap();
    assert_eq!(rows.len(), 9);
    for r in &rows {
        let sd = r.covariance.diagonal().map(f64::sqrt);
        assert!(r.covariance.cholesky().is_some() && sd.max() < 0.05, "{sd}");
    }
    // The files feed straight into hand-eye (here against themselves: a car's gentle turns
    // determine little, and the tool says so).
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&tum),
        "--b",
        s(&tum),
        "--cov-a",
        s(&cov),
        "--cov-b",
        s(&cov),
    ]);
    assert!(
        o.status.success() && text(&o).contains("NOT DETERMINED"),
        "{}",
        text(&o)
    );
}

#[test]
fn bad_scan_folders_give_clear_errors_or_counted_skips() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.tum");
    // No stamps.
    let ring: Vec<Vec3> = (0..2000)
        .map(|i| {
            let a = i as f64 * 0.0314;
            Vec3::new(10.0 * a.cos(), 10.0 * a.sin(), (i % 7) as f64 * 0.3 - 1.0)
        })
        .collect();
    let scan = write_kitti_bin(&PointCloud::from_points(ring));
    for k in 0..3 {
        std::fs::write(dir.path().join(format!("{k:06}.bin")), &scan).unwrap();
    }
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--out",
        s(&out),
        "--force",
        "--quiet",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("--rate HZ gives the scan rate"),
        "{}",
        text(&o)
    );
    // An empty scan and an all-NaN scan are skipped and counted.
    std::fs::write(dir.path().join("000003.bin"), []).unwrap();
    std::fs::write(
        dir.path().join("000004.bin"),
        write_kitti_bin(&PointCloud::from_points(vec![
            Vec3::new(f64::NAN, 0.0, 0.0);
            100
        ])),
    )
    .unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--rate",
        "10",
        "--out",
        s(&out),
        "--force",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("100 NaN/inf points dropped")
            && text(&o).contains("2 scans skipped for too few usable points"),
        "{}",
        text(&o)
    );
    // A truncated scan is skipped with a warning naming it; the run goes on.
    std::fs::write(dir.path().join("000005.bin"), &scan[..scan.len() - 3]).unwrap();
    let run = || {
        lidarcal(&[
            "odometry",
            "--scans",
            s(dir.path()),
            "--rate",
            "10",
            "--out",
            s(&out),
            "--force",
            "--quiet",
        ])
    };
    let o = run();
    assert!(
        o.status.success()
            && text(&o).contains("1 scans could not be read and were skipped")
            && text(&o).contains("000005.bin")
            && text(&o).contains("truncated"),
        "{}",
        text(&o)
    );
    // A folder that is mostly damaged is refused, naming the first bad file.
    let names: Vec<std::path::PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    for p in names.iter().take(names.len() * 2 / 3 + 1) {
        std::fs::write(p, [1u8, 2, 3]).unwrap();
    }
    let o = run();
    assert!(
        !o.status.success() && text(&o).contains("scans could not be read (first:"),
        "{}",
        text(&o)
    );
    // Config errors name the field.
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "scan_voxel_m = -1.0\n").unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--rate",
        "10",
        "--out",
        s(&out),
        "--force",
        "--config",
        s(&cfg),
    ]);
    assert!(
        !o.status.success()
            && text(&o).contains("odometry.scan_voxel_m: must be a positive number"),
        "{}",
        text(&o)
    );
    std::fs::write(&cfg, "deskew_passes = 3\n").unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--rate",
        "10",
        "--out",
        s(&out),
        "--force",
        "--config",
        s(&cfg),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("odometry.deskew_passes: must be 1 or 2"),
        "{}",
        text(&o)
    );
    std::fs::write(&cfg, "doubtful_match_deg = -1.0\n").unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--rate",
        "10",
        "--out",
        s(&out),
        "--force",
        "--config",
        s(&cfg),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("odometry.doubtful_match_deg: must be 0 (off)"),
        "{}",
        text(&o)
    );
    std::fs::write(&cfg, "voxel = 1.0\n").unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--rate",
        "10",
        "--out",
        s(&out),
        "--force",
        "--config",
        s(&cfg),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("unknown field"),
        "{}",
        text(&o)
    );
    // Outputs in a missing folder are refused before any work.
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(dir.path()),
        "--out",
        "/no/such/dir/a.tum",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("the folder /no/such/dir does not exist"),
        "{}",
        text(&o)
    );
    let o = lidarcal(&[
        "odometry",
        "--scans",
        "/no/such/dir",
        "--rate",
        "10",
        "--out",
        s(&out),
        "--force",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("/no/such/dir"),
        "{}",
        text(&o)
    );
}

/// When too few scans register to make a motion, the error says why: how many scans there
/// were, and what became of the skipped ones.
#[test]
fn too_few_registered_scans_are_refused_with_the_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.tum");
    let ring: Vec<Vec3> = (0..2000)
        .map(|i| {
            let a = i as f64 * 0.0314;
            Vec3::new(10.0 * a.cos(), 10.0 * a.sin(), (i % 7) as f64 * 0.3 - 1.0)
        })
        .collect();
    std::fs::write(
        dir.path().join("000000.bin"),
        write_kitti_bin(&PointCloud::from_points(ring)),
    )
    .unwrap();
    let run = || {
        lidarcal(&[
            "odometry",
            "--scans",
            s(dir.path()),
            "--rate",
            "10",
            "--out",
            s(&out),
            "--force",
            "--quiet",
        ])
    };
    let o = run();
    assert!(
        !o.status.success() && text(&o).contains("1 scan, and a motion needs 2"),
        "{}",
        text(&o)
    );
    std::fs::write(dir.path().join("000001.bin"), []).unwrap();
    let o = run();
    assert!(
        !o.status.success()
            && text(&o).contains("fewer than 2 of its 2 scans could be registered")
            && text(&o).contains("1 scans skipped for too few usable points (first:")
            && text(&o).contains("000001.bin"),
        "{}",
        text(&o)
    );
}
