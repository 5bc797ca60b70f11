//! `lidarcal snapshot`: a parked rig in the simulated tunnel, exact truth, no guess; three
//! scenes give a stated uncertainty, one gives none; bad inputs name the flag or the file.

mod common;

use common::{lidarcal, s, text};
use lidarcal_core::{so3, CalibrationResult, PointCloud, Pose, Vec3};
use lidarcal_io::pointcloud::pcd_write::write_pcd;
use lidarcal_sim::lidar::{scan, LidarModel};
use lidarcal_sim::raycast::Caster;
use lidarcal_sim::rig::{Motion, Profile};
use lidarcal_sim::world::tunnel::TunnelParams;
use lidarcal_sim::world::World;
use nalgebra::Translation3;
use std::path::Path;

/// The demo's rig: two VLP-16 (the second turned 90 deg) and an OS1-64 pitched 8.6 deg below
/// the first, `robot_from_lidar` each.
fn rig() -> [(&'static str, LidarModel, Pose); 3] {
    let pose = |t: [f64; 3], phi: [f64; 3]| {
        Pose::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            so3::exp(&Vec3::from(phi)),
        )
    };
    [
        (
            "lidar_a",
            LidarModel::vlp16(),
            pose([0.0, 0.0, 0.5], [0.0; 3]),
        ),
        (
            "lidar_b",
            LidarModel::vlp16(),
            pose([-0.5, 0.32, 0.5], [0.0, 0.0, 90f64.to_radians()]),
        ),
        (
            "lidar_c",
            LidarModel::os1_64(),
            pose([0.3, 0.0, 0.05], [0.0, 8.6f64.to_radians(), 0.0]),
        ),
    ]
}

/// Scenes of the parked rig: at `stops` seconds along a legged robot's path through a
/// tunnel, each lidar's scan taken standing still, written as `dir/SCENE/NAME.pcd`.
fn write_scenes(dir: &Path, seed: u64, stops: &[f64]) -> Vec<std::path::PathBuf> {
    let (world, shape) = World::tunnel(
        &TunnelParams {
            length_m: 60.0,
            ..TunnelParams::default()
        },
        seed,
    );
    let caster = Caster::new(world);
    let motion = Motion {
        ground: &shape,
        speed_mps: 1.0,
        profile: Profile::Legged,
        base_height_m: 0.6,
    };
    let mut out = Vec::new();
    for (k, t) in stops.iter().enumerate() {
        let scene = dir.join(format!("scene{k}"));
        std::fs::create_dir_all(&scene).unwrap();
        let world_from_robot = motion.pose(*t);
        for (i, (name, model, robot_from_lidar)) in rig().into_iter().enumerate() {
            let at = world_from_robot * robot_from_lidar;
            let mut cloud: PointCloud = scan(
                &caster,
                &model,
                0.0,
                |_| at,
                1000 * seed + 11 * k as u64 + i as u64,
            );
            cloud.time_s = None;
            std::fs::write(scene.join(format!("{name}.pcd")), write_pcd(&cloud)).unwrap();
        }
        out.push(scene);
    }
    out
}

fn truth(name: &str) -> Pose {
    let r = rig();
    let a = r[0].2;
    let b = r.iter().find(|l| l.0 == name).unwrap().2;
    a.inverse() * b
}

/// Translation [m] and rotation [deg] between two poses.
fn gap(a: &Pose, b: &Pose) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle().to_degrees())
}

fn results(dir: &Path) -> Vec<CalibrationResult> {
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("snapshot.json")).unwrap()).unwrap();
    serde_json::from_value(v["results"].clone()).unwrap()
}

#[test]
fn a_parked_rig_is_found_without_a_guess_and_three_scenes_state_its_uncertainty() {
    let dir = tempfile::tempdir().unwrap();
    let scenes = write_scenes(dir.path(), 7, &[3.0, 14.0, 27.0]);
    // One scene, scan by scan: the truth within millimetres, no uncertainty stated.
    let one = dir.path().join("one");
    let lidar = |n: &str| format!("{n}={}", s(&scenes[0].join(format!("{n}.pcd"))));
    let (a, b, c) = (lidar("lidar_a"), lidar("lidar_b"), lidar("lidar_c"));
    let o = lidarcal(&[
        "snapshot",
        "--lidar",
        &a,
        "--lidar",
        &b,
        "--lidar",
        &c,
        "--out",
        s(&one),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("no uncertainty is stated"),
        "{}",
        text(&o)
    );
    // What the run read is on record: each scene's scans by lidar, the command, the config.
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(one.join("snapshot.json")).unwrap()).unwrap();
    let scans = &v["inputs"]["scenes"][0][1];
    assert_eq!(scans[1]["name"], "lidar_b");
    assert_eq!(scans[1]["kind"], "file");
    assert_eq!(scans[1]["path"], s(&scenes[0].join("lidar_b.pcd")));
    assert_eq!(v["inputs"]["command"][1], "snapshot");
    assert!(v["inputs"]["config_toml"]
        .as_str()
        .unwrap()
        .contains("[refine]"));
    for r in results(&one) {
        let (dt, dr) = gap(&r.parent_from_child().unwrap(), &truth(&r.child_frame));
        eprintln!(
            "one scene: {}: {:.2} cm / {:.3} deg",
            r.child_frame,
            dt * 100.0,
            dr
        );
        assert!(
            dt < 0.02 && dr < 0.3,
            "{}: {dt} m / {dr} deg",
            r.child_frame
        );
        assert!(
            r.time_offset_std_s > 1.0,
            "the clock offset is not measured"
        );
        assert!(r
            .observability
            .unobservable
            .iter()
            .any(|u| u.label == "time offset"));
    }
    // The report says so in words, and claims nothing well determined.
    let report = std::fs::read_to_string(one.join("report.html")).unwrap();
    assert_eq!(
        report.matches("no uncertainty stated").count(),
        12,
        "6 components of 2 lidars"
    );
    assert_eq!(
        report
            .matches("not measured: the data say nothing of the clocks")
            .count(),
        2
    );
    assert!(!report.contains("well determined (std"));
    // Three scenes: a stated covariance, honest about the truth.
    let three = dir.path().join("three");
    let mut args = vec!["snapshot".to_string()];
    for d in &scenes {
        args.extend(["--scene".to_string(), s(d).to_string()]);
    }
    args.extend([
        "--reference".into(),
        "lidar_a".into(),
        "--out".into(),
        s(&three).into(),
    ]);
    let o = lidarcal(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o));
    for r in results(&three) {
        let est = r.parent_from_child().unwrap();
        let (dt, dr) = gap(&est, &truth(&r.child_frame));
        let c = &r.covariance_ros;
        let worst_sd = (0..6).map(|k| c[k][k].sqrt()).fold(0.0, f64::max);
        eprintln!(
            "three scenes: {}: {:.2} cm / {:.3} deg, largest stated std {:.4}",
            r.child_frame,
            dt * 100.0,
            dr,
            worst_sd
        );
        // Each axis within 4 stated standard deviations (the parent's axes).
        let e = lidarcal_core::se3::log(&(truth(&r.child_frame).inverse() * est));
        let rot = est.rotation * Vec3::new(e[3], e[4], e[5]);
        let err = [dt, dt, dt, rot.x, rot.y, rot.z];
        let d = est.translation.vector - truth(&r.child_frame).translation.vector;
        let err = [d.x, d.y, d.z, err[3], err[4], err[5]];
        let z: Vec<f64> = (0..6).map(|k| err[k] / c[k][k].sqrt()).collect();
        eprintln!("  z {z:.2?}");
        assert!(
            z.iter().all(|z| z.abs() < 4.0),
            "{}: z {z:?}",
            r.child_frame
        );
        assert!(
            dt < 0.02 && dr < 0.3,
            "{}: {dt} m / {dr} deg",
            r.child_frame
        );
    }
    let report = std::fs::read_to_string(three.join("report.html")).unwrap();
    assert!(!report.contains("no uncertainty stated"));
    assert!(
        report.contains("<section id=\"answer\">") && report.contains("A snapshot has no clock")
    );
    for f in [
        "extrinsics.yaml",
        "lidar_b.urdf.xml",
        "lidar_c.urdf.xml",
        "static_transforms.sh",
    ] {
        assert!(three.join(f).is_file(), "{f}");
    }
}

/// The three-scene uncertainty over many tunnels (`LIDARCAL_SNAPSHOT_SEEDS=A-B`, off by
/// default): each axis's error in stated standard deviations, and how often it exceeds 2
/// and 3 (a normal error: 4.6% and 0.3%).
#[test]
fn the_stated_uncertainty_over_many_tunnels() {
    let Ok(seeds) = std::env::var("LIDARCAL_SNAPSHOT_SEEDS") else {
        return;
    };
    let (a, b) = seeds.split_once('-').expect("LIDARCAL_SNAPSHOT_SEEDS=A-B");
    let (a, b): (u64, u64) = (a.parse().unwrap(), b.parse().unwrap());
    let mut all_z = Vec::new();
    let (mut t2, mut r2, mut n) = (0.0, 0.0, 0);
    for seed in a..=b {
        let dir = tempfile::tempdir().unwrap();
        let stops = [
            2.0 + (seed % 5) as f64,
            14.0 + (seed % 7) as f64,
            27.0 + (seed % 3) as f64,
        ];
        let scenes = write_scenes(dir.path(), seed, &stops);
        let out = dir.path().join("out");
        let mut args = vec!["snapshot".to_string()];
        for d in &scenes {
            args.extend(["--scene".to_string(), s(d).to_string()]);
        }
        args.extend([
            "--reference".into(),
            "lidar_a".into(),
            "--out".into(),
            s(&out).into(),
        ]);
        let o = lidarcal(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(o.status.success(), "seed {seed}: {}", text(&o));
        for r in results(&out) {
            let est = r.parent_from_child().unwrap();
            let t = truth(&r.child_frame);
            let e = lidarcal_core::se3::log(&(t.inverse() * est));
            let rot = est.rotation * Vec3::new(e[3], e[4], e[5]);
            let d = est.translation.vector - t.translation.vector;
            let err = [d.x, d.y, d.z, rot.x, rot.y, rot.z];
            let c = &r.covariance_ros;
            let z: Vec<f64> = (0..6).map(|k| err[k] / c[k][k].sqrt()).collect();
            let (dt, dr) = gap(&est, &t);
            t2 += dt * dt;
            r2 += dr * dr;
            n += 1;
            println!(
                "seed {seed} {}: {:.2} cm / {:.3} deg, z {z:.2?}",
                r.child_frame,
                100.0 * dt,
                dr
            );
            all_z.extend(z);
        }
    }
    let share = |k: f64| all_z.iter().filter(|z| z.abs() > k).count() as f64 / all_z.len() as f64;
    println!(
        "{n} extrinsics: RMS {:.2} cm / {:.3} deg; |z| > 2: {:.1}%, > 3: {:.1}%",
        100.0 * (t2 / n as f64).sqrt(),
        (r2 / n as f64).sqrt(),
        100.0 * share(2.0),
        100.0 * share(3.0)
    );
    assert!(
        share(3.0) < 0.05,
        "{:.1}% beyond 3 sigma",
        100.0 * share(3.0)
    );
}

#[test]
fn bad_snapshot_inputs_name_the_flag_or_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenes = write_scenes(d, 7, &[3.0]);
    let a = format!("lidar_a={}", s(&scenes[0].join("lidar_a.pcd")));
    let b = format!("lidar_b={}", s(&scenes[0].join("lidar_b.pcd")));
    let out = d.join("out");
    let nan = d.join("nan.pcd");
    std::fs::write(
        &nan,
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\nnan nan nan\nnan 1 2\n",
    )
    .unwrap();
    let lonely = d.join("lonely");
    std::fs::create_dir_all(&lonely).unwrap();
    std::fs::copy(scenes[0].join("lidar_a.pcd"), lonely.join("lidar_a.pcd")).unwrap();
    let other = d.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::copy(scenes[0].join("lidar_a.pcd"), other.join("lidar_a.pcd")).unwrap();
    std::fs::copy(scenes[0].join("lidar_b.pcd"), other.join("lidar_x.pcd")).unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--lidar".into(), a.clone()], "at least two lidars"),
        (
            vec![
                "--lidar".into(),
                a.clone(),
                "--lidar".into(),
                "lidar_b=/no/such.pcd".into(),
            ],
            "/no/such.pcd: no such file",
        ),
        (
            vec![
                "--lidar".into(),
                a.clone(),
                "--lidar".into(),
                format!("lidar_b={}", s(&nan)),
            ],
            "nan.pcd",
        ),
        (
            vec![
                "--lidar".into(),
                a.clone(),
                "--lidar".into(),
                b.clone(),
                "--scene".into(),
                s(d).into(),
            ],
            "not both",
        ),
        (
            vec!["--scene".into(), s(&lonely).into()],
            "a scene needs one per lidar",
        ),
        (
            vec![
                "--scene".into(),
                s(&scenes[0]).into(),
                "--scene".into(),
                s(&other).into(),
            ],
            "every scene needs one scan of every lidar",
        ),
        (
            vec![
                "--lidar".into(),
                a.clone(),
                "--lidar".into(),
                b.clone(),
                "--guess".into(),
                "lidar_b=1,2,3".into(),
            ],
            "expected six finite numbers",
        ),
        (
            vec![
                "--lidar".into(),
                a.clone(),
                "--lidar".into(),
                b.clone(),
                "--guess".into(),
                "lidar_x=0,0,0,0,0,0".into(),
            ],
            "no lidar other than the reference is named 'lidar_x'",
        ),
        (
            vec![
                "--lidar".into(),
                a.clone(),
                "--lidar".into(),
                b.clone(),
                "--reference".into(),
                "top".into(),
            ],
            "--reference top: no lidar is named 'top'",
        ),
        (
            vec!["--lidar".into(), a.clone(), "--lidar".into(), b.clone()],
            "--out DIR is required",
        ),
    ];
    for (mut args, expected) in cases {
        args.insert(0, "snapshot".into());
        if !args.iter().any(|x| x == "--out") && expected != "--out DIR is required" {
            args.extend(["--out".into(), s(&out).into()]);
        }
        let o = lidarcal(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let t = text(&o);
        assert!(!o.status.success(), "{args:?} succeeded: {t}");
        assert!(
            t.contains(expected),
            "{args:?}: expected '{expected}' in: {t}"
        );
        assert!(!t.contains("panicked"), "{args:?}: {t}");
    }
}

/// The simulator's parked rig recorded as a ROS1 bag: `snapshot` takes each topic's scan and
/// finds the truth; `calibrate` on the same scans refuses (no motion) and points to the
/// snapshot; a recording of a rig that moves is named.
#[test]
fn a_parked_recording_is_a_snapshot_and_a_moving_one_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bag = d.join("parked.bag");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&d.join("parked")),
        "--duration",
        "0.5",
        "--profile",
        "parked",
        "--seed",
        "5",
        "--bag",
        s(&bag),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let topic = |n: &str| format!("{n}={}:/{n}/points", s(&bag));
    let out = d.join("snap");
    let o = lidarcal(&[
        "snapshot",
        "--lidar",
        &topic("lidar_a"),
        "--lidar",
        &topic("lidar_b"),
        "--lidar",
        &topic("lidar_c"),
        "--out",
        s(&out),
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(!t.contains("the rig moved"), "{t}");
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("parked/truth.json")).unwrap()).unwrap();
    for r in results(&out) {
        let l = truth["lidars"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["name"] == r.child_frame.as_str())
            .unwrap();
        let e: CalibrationResult = serde_json::from_value(l["extrinsic"].clone()).unwrap();
        let (dt, dr) = gap(
            &e.parent_from_child().unwrap(),
            &r.parent_from_child().unwrap(),
        );
        eprintln!(
            "parked bag: {}: {:.2} cm / {dr:.3} deg",
            r.child_frame,
            100.0 * dt
        );
        assert!(
            dt < 0.02 && dr < 0.3,
            "{}: {dt} m / {dr} deg",
            r.child_frame
        );
    }
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("lidar_a={}", s(&d.join("parked/lidar_a"))),
        "--lidar",
        &format!("lidar_b={}", s(&d.join("parked/lidar_b"))),
        "--out",
        s(&d.join("cal")),
        "--quiet",
    ]);
    assert!(!o.status.success());
    assert!(text(&o).contains("lidarcal snapshot"), "{}", text(&o));
    // A legged robot walking: the snapshot warns that the rig moved.
    let moving = d.join("moving.bag");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&d.join("moving")),
        "--duration",
        "0.3",
        "--seed",
        "5",
        "--bag",
        s(&moving),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let topic = |n: &str| format!("{n}={}:/{n}/points", s(&moving));
    let o = lidarcal(&[
        "snapshot",
        "--lidar",
        &topic("lidar_a"),
        "--lidar",
        &topic("lidar_b"),
        "--out",
        s(&d.join("snap2")),
    ]);
    assert!(text(&o).contains("the rig moved"), "{}", text(&o));
}
