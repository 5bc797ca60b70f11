//! `lidarcal simulate`: deterministic output, different worlds for different seeds, the files
//! the other commands read, and bad configs that name the field.

mod common;

use common::{lidarcal, s, text};
use std::path::Path;

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_gives_byte_identical_output_and_another_seed_another_world() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    for (dir, seed) in [(&a, "3"), (&b, "3"), (&c, "4")] {
        let o = lidarcal(&[
            "simulate",
            "--out",
            s(dir.path()),
            "--seed",
            seed,
            "--duration",
            "0.5",
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let (fa, fb, fc) = (files(a.path()), files(b.path()), files(c.path()));
    assert_eq!(
        fa.len(),
        3 * 5 + 3 + 3 + 3 + 1 + 1,
        "5 scans and a timestamps.txt per lidar, 3 trajectories and their dense versions, truth.json, the manifest"
    );
    assert!(fa == fb, "same seed, same bytes");
    // A second run into the same folder would replace the first's: refused.
    let o = lidarcal(&["simulate", "--out", s(a.path()), "--duration", "0.5"]);
    assert!(
        !o.status.success() && text(&o).contains("earlier `lidarcal simulate` run"),
        "{}",
        text(&o)
    );
    let scans_differ = fa
        .iter()
        .zip(&fc)
        .any(|(x, y)| x.0.ends_with(".pcd") && x.1 != y.1);
    assert!(scans_differ, "another seed, another world");
    // The scans carry per-point time and ring, and read back as a scan folder.
    let folder =
        lidarcal_io::pointcloud::folder::open_scan_folder(&a.path().join("lidar_b"), None).unwrap();
    let (cloud, _) = lidarcal_io::pointcloud::read_scan(&folder.files[0]).unwrap();
    assert!(cloud.len() > 10_000 && cloud.time_s.is_some() && cloud.ring.is_some());
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.path().join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["lidars"][1]["extrinsic"]["parent_frame"], "lidar_a");
    assert_eq!(truth["lidars"][1]["extrinsic"]["child_frame"], "lidar_b");
}

#[test]
fn bad_configs_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.toml");
    let base = "seed = 1\nduration_s = 1.0\nprofile = \"legged\"\nspeed_mps = 1.0\ntunnel_length_m = 50.0\n";
    let lidar = |model: &str, rate: &str, q: &str| {
        format!("[[lidar]]\nname = \"a\"\nmodel = \"{model}\"\nrate_hz = {rate}\ntranslation_m = [0.0, 0.0, 0.4]\nrotation_xyzw = {q}\n")
    };
    for (body, expected) in [
        (
            format!("{base}{}", lidar("vlp16", "-10.0", "[0.0, 0.0, 0.0, 1.0]")),
            "lidar[0] (a).rate_hz",
        ),
        (
            format!("{base}{}", lidar("hdl-999", "10.0", "[0.0, 0.0, 0.0, 1.0]")),
            "lidar[0] (a).model: unknown 'hdl-999'",
        ),
        (
            format!("{base}{}", lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 2.0]")),
            "lidar[0] (a).rotation_xyzw: norm 2.0000",
        ),
        (
            base.replace("tunnel_length_m = 50.0", "tunnel_length_m = 0.0")
                + &lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]"),
            "tunnel_length_m must be at least 10 m",
        ),
        (base.to_string() + "lidar = []\n", "at least one lidar"),
        (format!("{base}colour = \"red\"\n"), "unknown field"),
        (
            format!(
                "world = \"moon\"\n{base}{}",
                lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]")
            ),
            "world: unknown 'moon'",
        ),
        (
            format!(
                "{base}[[body]]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1.0, -1.0, 1.0]\n{}",
                lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]")
            ),
            "body[0]: min_m must be below max_m",
        ),
        (
            format!(
                "{base}[[body]]\nmin_m = [-1.0, -1.0, -1.0]\nmax_m = [1.0, 1.0, 1.0]\n{}",
                lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]")
            ),
            "lies inside a body box",
        ),
        (
            format!(
                "tunnel_half_width_m = 0.3\n{base}{}",
                lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]")
            ),
            "tunnel_half_width_m must be between 0.8 m",
        ),
        (
            format!(
                "tunnel_height_m = nan\n{base}{}",
                lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]")
            ),
            "tunnel_height_m must be between 1.8 m",
        ),
        (
            format!(
                "tunnel_duct_radius_m = -0.1\n{base}{}",
                lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]")
            ),
            "tunnel_duct_radius_m must be between 0",
        ),
    ] {
        std::fs::write(&cfg, body).unwrap();
        let o = lidarcal(&[
            "simulate",
            "--out",
            s(&dir.path().join("out")),
            "--config",
            s(&cfg),
        ]);
        assert!(
            !o.status.success() && text(&o).contains(expected),
            "expected '{expected}' in: {}",
            text(&o)
        );
    }
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&dir.path().join("out")),
        "--profile",
        "flying",
        "--duration",
        "0.2",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("profile: unknown 'flying'"),
        "{}",
        text(&o)
    );
}

#[test]
fn odometry_tracks_each_simulated_lidar_within_one_percent_per_100_m() {
    // The acceptance of the simulator issue (and the odometry issue's drift check): the demo's
    // rig, 60 s (60 m) through the tunnel, through the two commands a user runs; drift over
    // segments of 10-40 m.
    let dir = tempfile::tempdir().unwrap();
    let o = lidarcal(&["simulate", "--out", s(dir.path())]);
    assert!(o.status.success(), "{}", text(&o));
    let cfg = dir.path().join("odometry.toml");
    std::fs::write(
        &cfg,
        "map_voxel_m = 0.5\nscan_voxel_m = 0.3\ncoarse_voxel_m = 2.0\n",
    )
    .unwrap();
    // lidar_b's clock runs 37 ms ahead of lidar_a's, on which the truth is stamped.
    for (name, clock) in [("lidar_a", 0.0), ("lidar_b", 0.037)] {
        let out = dir.path().join(format!("{name}.tum"));
        let o = lidarcal(&[
            "odometry",
            "--scans",
            s(&dir.path().join(name)),
            "--out",
            s(&out),
            "--config",
            s(&cfg),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let (est, _) = lidarcal_io::read_trajectory(&out, None, None).unwrap();
        let (truth, _) =
            lidarcal_io::read_trajectory(&dir.path().join(format!("truth_{name}.tum")), None, None)
                .unwrap();
        // Deskewed scans are stamped at their sweep's middle: the scan stamp (0, 0.1, ...) plus
        // half of the 0.1 s sweep (its last firing is at 0.0999 s).
        let mid = 0.5 * 0.1 * 1799.0 / 1800.0;
        assert!(
            (est.poses[0].t_s - clock - mid).abs() < 1e-6,
            "{}",
            est.poses[0].t_s
        );
        let (mut r, mut e) = (Vec::new(), Vec::new());
        for p in &est.poses {
            if let Some(q) = truth.pose_at(p.t_s - clock) {
                r.push(q);
                e.push(p.world_from_sensor);
            }
        }
        assert!(r.len() > 590, "{name}: {} poses", r.len());
        let d = lidarcal_core::drift::drift(&r, &e, &[10.0, 20.0, 40.0], 5).unwrap();
        assert!(d.path_length_m > 55.0, "{d:?}");
        assert!(d.translation_percent < 1.0, "{name}: {d:?}");
    }
}

#[test]
fn the_hall_livox_and_figure8_configs_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.toml");
    std::fs::write(
        &cfg,
        "seed = 2\nduration_s = 0.35\nprofile = \"figure8-ramp\"\nworld = \"hall\"\nspeed_mps = 0.8\ntunnel_length_m = 50.0\n\
         [[lidar]]\nname = \"os\"\nmodel = \"os1-128\"\ntranslation_m = [0.0, 0.0, 0.5]\nrotation_xyzw = [0.0, 0.0, 0.0, 1.0]\n\
         [[lidar]]\nname = \"livox\"\nmodel = \"livox\"\ntranslation_m = [0.3, 0.0, 0.3]\nrotation_xyzw = [0.0, 0.0, 0.0, 1.0]\nclock_offset_s = 0.037\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = lidarcal(&["simulate", "--out", s(&out), "--config", s(&cfg)]);
    assert!(o.status.success(), "{}", text(&o));
    for (name, rays) in [("os", 128 * 1024), ("livox", 10_000)] {
        let folder =
            lidarcal_io::pointcloud::folder::open_scan_folder(&out.join(name), None).unwrap();
        assert_eq!(folder.files.len(), 3);
        let (cloud, _) = lidarcal_io::pointcloud::read_scan(&folder.files[0]).unwrap();
        // The hall is closed: nearly every ray returns.
        assert!(
            cloud.len() as f64 > 0.95 * rays as f64,
            "{name}: {}",
            cloud.len()
        );
    }
    let stamps = std::fs::read_to_string(out.join("livox/timestamps.txt")).unwrap();
    assert!(
        stamps.starts_with("0.037"),
        "the clock offset is in the stamps: {stamps}"
    );
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["lidars"][1]["extrinsic"]["time_offset_s"], 0.037);
}

#[test]
fn a_wheeled_robot_in_the_hall_gets_an_honest_answer_about_height() {
    // Planar motion: every rotation axis is vertical, so the height between the lidars cannot
    // be determined. Through simulate, odometry and handeye, the tool must say so and still
    // get the rest right.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.toml");
    std::fs::write(
        &cfg,
        "seed = 3\nduration_s = 30.0\nprofile = \"wheeled\"\nworld = \"hall\"\nspeed_mps = 1.0\ntunnel_length_m = 50.0\n\
         [[lidar]]\nname = \"lidar_a\"\nmodel = \"vlp16\"\ntranslation_m = [0.2, 0.0, 0.75]\nrotation_xyzw = [0.0, 0.0, 0.0, 1.0]\n\
         [[lidar]]\nname = \"lidar_b\"\nmodel = \"vlp16\"\ntranslation_m = [-0.3, 0.3, 0.5]\nrotation_xyzw = [0.0, 0.0, 0.7071068, 0.7071068]\n",
    )
    .unwrap();
    let sim = dir.path().join("sim");
    let o = lidarcal(&["simulate", "--out", s(&sim), "--config", s(&cfg)]);
    assert!(o.status.success(), "{}", text(&o));
    let odo_cfg = dir.path().join("odometry.toml");
    std::fs::write(
        &odo_cfg,
        "map_voxel_m = 0.5\nscan_voxel_m = 0.3\ncoarse_voxel_m = 2.0\n",
    )
    .unwrap();
    for n in ["lidar_a", "lidar_b"] {
        let o = lidarcal(&[
            "odometry",
            "--scans",
            s(&sim.join(n)),
            "--out",
            s(&dir.path().join(format!("{n}.tum"))),
            "--cov-out",
            s(&dir.path().join(format!("{n}.cov"))),
            "--config",
            s(&odo_cfg),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let p = |f: &str| dir.path().join(f);
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&p("lidar_a.tum")),
        "--b",
        s(&p("lidar_b.tum")),
        "--cov-a",
        s(&p("lidar_a.cov")),
        "--cov-b",
        s(&p("lidar_b.cov")),
        "--pair-interval",
        "1.5",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("translation along z of lidar_a"),
        "{}",
        text(&o)
    );
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = r["translation_m"].as_array().unwrap();
    let (x, y) = (t[0].as_f64().unwrap(), t[1].as_f64().unwrap());
    assert!((x + 0.5).abs() < 0.03 && (y - 0.3).abs() < 0.03, "{t:?}");
}

/// Any duration fits the default world (the tunnel is fitted to the run); a tunnel length
/// given explicitly may still refuse; `--world` picks the hall without a config file.
#[test]
fn the_default_world_fits_any_duration_and_world_is_a_flag() {
    use lidarcal_pipeline::simulate::SimConfig;
    let long = SimConfig {
        duration_s: 600.0,
        ..Default::default()
    };
    assert!(long.validate().is_ok());
    assert!(long.tunnel_length() >= 620.0);
    assert_eq!(
        SimConfig::default().tunnel_length(),
        120.0,
        "the demo's world is unchanged"
    );
    let short = SimConfig {
        tunnel_length_m: Some(50.0),
        ..Default::default()
    };
    let e = short.validate().err().unwrap().to_string();
    assert!(e.contains("the robot would leave the tunnel"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(dir.path()),
        "--world",
        "hall",
        "--profile",
        "wheeled",
        "--duration",
        "0.3",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    assert_eq!(truth["config"]["world"], "hall");
    let o = lidarcal(&["simulate", "--out", s(dir.path()), "--world", "moon"]);
    assert!(
        !o.status.success() && text(&o).contains("moon"),
        "{}",
        text(&o)
    );
}

/// In a drift 2.6 m wide the odometry fits its lengths to the scene (finer voxels,
/// a nearer range cut) and says so; a config's keys are kept, and `fit_to_scene = false`
/// keeps the defaults.
#[test]
fn a_narrow_drift_gets_lengths_fitted_to_it_and_a_config_keeps_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim.toml");
    std::fs::write(
        &sim,
        r#"seed = 5
duration_s = 15.0
profile = "legged"
tunnel_half_width_m = 1.3
tunnel_height_m = 2.6
tunnel_duct_radius_m = 0.0
speed_mps = 1.0
[[body]]
min_m = [-0.45, -0.22, -0.15]
max_m = [0.45, 0.22, 0.15]
[[lidar]]
name = "lidar_a"
model = "vlp16"
translation_m = [0.2, 0.0, 0.75]
rotation_xyzw = [0.0, 0.0, 0.0, 1.0]
"#,
    )
    .unwrap();
    let out = dir.path().join("sim");
    let o = lidarcal(&["simulate", "--config", s(&sim), "--out", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    let run = |config: Option<&str>| {
        let traj = dir.path().join("a.tum");
        let mut args = vec![
            "odometry".to_string(),
            "--scans".into(),
            s(&out.join("lidar_a")).into(),
            "--out".into(),
            s(&traj).into(),
            "--quiet".into(),
            "--force".into(),
        ];
        if let Some(c) = config {
            let cfg = dir.path().join("odo.toml");
            std::fs::write(&cfg, c).unwrap();
            args.extend(["--config".to_string(), s(&cfg).into()]);
        }
        let args: Vec<&str> = args.iter().map(|a| a.as_str()).collect();
        let o = lidarcal(&args);
        assert!(o.status.success(), "{}", text(&o));
        let (est, _) = lidarcal_io::read_trajectory(&traj, None, None).unwrap();
        let (truth, _) =
            lidarcal_io::read_trajectory(&out.join("truth_lidar_a.tum"), None, None).unwrap();
        let (mut r, mut e) = (Vec::new(), Vec::new());
        for p in &est.poses {
            if let Some(q) = truth.pose_at(p.t_s) {
                r.push(q);
                e.push(p.world_from_sensor);
            }
        }
        let d = lidarcal_core::drift::drift(&r, &e, &[5.0, 10.0], 5).unwrap();
        (text(&o), d.translation_percent)
    };
    let (said, drift) = run(None);
    let fit = said
        .lines()
        .find(|l| l.starts_with("scene: median range"))
        .unwrap_or_else(|| panic!("{said}"));
    assert!(fit.contains("narrower than 2.5 m: voxels 0."), "{fit}");
    assert!(drift < 1.0, "fitted: {drift}% over 5-10 m\n{said}");
    let (said, _) = run(Some("map_voxel_m = 1.0\n"));
    assert!(
        said.contains("voxels 1.00 / 0."),
        "the given map voxel kept: {said}"
    );
    let (said, _) = run(Some("fit_to_scene = false\n"));
    assert!(!said.contains("scene:"), "{said}");
}

/// Every field of a simulator config takes its default: `--print-config` prints them (and
/// reads back), and a config of a seed and one named lidar runs.
#[test]
fn a_simulator_config_takes_every_default() {
    let dir = tempfile::tempdir().unwrap();
    let o = lidarcal(&["simulate", "--print-config"]);
    assert!(o.status.success(), "{}", text(&o));
    let printed = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        printed.contains("speed_mps = 1.0") && printed.contains("[[lidar]]"),
        "{printed}"
    );
    let full = dir.path().join("full.toml");
    std::fs::write(&full, &printed).unwrap();
    let small = dir.path().join("small.toml");
    std::fs::write(
        &small,
        "seed = 4\nprofile = \"parked\"\n[[lidar]]\nname = \"only\"\n",
    )
    .unwrap();
    for (k, cfg) in [&full, &small].into_iter().enumerate() {
        let out = dir.path().join(format!("run{k}"));
        let o = lidarcal(&[
            "simulate",
            "--config",
            s(cfg),
            "--out",
            s(&out),
            "--duration",
            "0.3",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(out.join("truth.json").is_file());
    }
    assert!(dir.path().join("run1/only/timestamps.txt").is_file());
}
