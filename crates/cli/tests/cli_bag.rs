//! Recordings end to end: `lidarcal info` on real bags of three writers (ROS1, ROS2 db3, MCAP),
//! poses from bags as trajectories, a simulated run calibrated from its bag and its MCAP
//! exactly as from its scan folders, and damaged recordings.

mod common;

use common::{data_dir, lidarcal, s, text};
use std::path::Path;

/// The topic lines of `lidarcal info`: (name, type, count).
fn topics(out: &str) -> Vec<(String, String, usize)> {
    out.lines()
        .skip_while(|l| !l.starts_with("topics:"))
        .skip(1)
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            Some((
                w.first()?.to_string(),
                w.get(1)?.to_string(),
                w.get(2)?.parse().ok()?,
            ))
        })
        .collect()
}

/// The counts the rosbags package reports for the evo test bags (SOURCE.md, and `rosbags`
/// 0.11.9 run on them).
#[test]
fn real_bags_list_their_topics_and_counts() {
    let Some(d) = data_dir() else { return };
    let d = d.join("evo_testdata");
    let cases: [(&str, &[(&str, usize)]); 4] = [
        (
            "ROS_example.bag",
            &[("groundtruth", 12765), ("ORB-SLAM", 8362), ("S-PTAM", 5439)],
        ),
        ("tf_example.bag", &[("/tf_static", 1), ("/tf", 517)]),
        ("tf_example", &[("/tf_static", 1), ("/tf", 517)]),
        (
            "nav2_turtlebot.mcap",
            &[
                ("/odom", 2639),
                ("/amcl_pose", 135),
                ("/tf", 5422),
                ("/tf_static", 1),
            ],
        ),
    ];
    for (file, want) in cases {
        let o = lidarcal(&["info", s(&d.join(file))]);
        let out = text(&o);
        assert!(o.status.success(), "{file}: {out}");
        let got = topics(&out);
        assert_eq!(got.len(), want.len(), "{file}: {out}");
        for (name, count) in want {
            let t = got
                .iter()
                .find(|t| t.0 == *name)
                .unwrap_or_else(|| panic!("{file}: no {name}: {out}"));
            assert_eq!(t.2, *count, "{file} {name}");
        }
    }
}

/// Pose topics of real bags read as trajectories: the evo example's ground truth against its
/// own copy in the same bag is the identity at zero offset.
#[test]
fn pose_topics_are_trajectories() {
    let Some(d) = data_dir() else { return };
    let bag = d.join("evo_testdata/nav2_turtlebot.mcap");
    let out = tempfile::tempdir().unwrap();
    let spec = format!("{}:/odom", s(&bag));
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("a={spec}"),
        "--lidar",
        &format!("b={spec}"),
        "--out",
        s(out.path()),
        "--quiet",
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("result.json")).unwrap())
            .unwrap();
    let tr = r["translation_m"].as_array().unwrap();
    for v in tr {
        assert!(v.as_f64().unwrap().abs() < 1e-6, "{r}");
    }
    // handeye reads bag topics too.
    let he = out.path().join("he.json");
    let o = lidarcal(&["handeye", "--a", &spec, "--b", &spec, "--out", s(&he)]);
    assert!(o.status.success(), "{}", text(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&he).unwrap()).unwrap();
    for v in r["translation_m"].as_array().unwrap() {
        assert!(v.as_f64().unwrap().abs() < 1e-6, "{r}");
    }
    // A trajectory topic is read; one that is not a pose type is refused by name.
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("a={spec}"),
        "--lidar",
        &format!("b={}:/tf_static", s(&bag)),
        "--out",
        s(&out.path().join("refused")),
        "--quiet",
    ]);
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("/tf_static") && t.contains("tf2_msgs"),
        "{t}"
    );
}

/// A JSON value without its warnings and its inputs on record (they name the sources, folders
/// or bag topics).
fn without_warnings(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.remove("warnings");
            m.remove("inputs");
            m.values_mut().for_each(without_warnings);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(without_warnings),
        _ => {}
    }
}

fn same_files(a: &Path, b: &Path) {
    let mut n = 0;
    for e in std::fs::read_dir(a).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        if name == "log.txt" || name == "report.html" {
            continue; // stage times and warnings; the page names the inputs, which differ
        }
        if p.is_dir() {
            // The merged map's pictures: the same scans, placed alike.
            same_files(&p, &b.join(&name));
            continue;
        }
        let x = std::fs::read(&p).unwrap();
        let y = std::fs::read(b.join(&name)).unwrap_or_default();
        if name.ends_with(".json") {
            let mut x: serde_json::Value = serde_json::from_slice(&x).unwrap();
            let mut y: serde_json::Value = serde_json::from_slice(&y).unwrap();
            without_warnings(&mut x);
            without_warnings(&mut y);
            // Every number, to the last bit (serde_json writes the shortest exact digits).
            assert!(
                x == y,
                "{name} differs between {} and {}",
                a.display(),
                b.display()
            );
        } else {
            assert!(
                x == y,
                "{name} differs between {} and {}",
                a.display(),
                b.display()
            );
        }
        n += 1;
    }
    assert!(n >= 10 || a.ends_with("pictures"), "{n} files compared");
}

/// `simulate --bag --mcap`, then `calibrate` from the folders, the bag and the MCAP: every
/// output byte the same.
#[test]
fn a_simulated_run_calibrates_from_its_bag_exactly_as_from_its_folders() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, bag, mcap) = (
        dir.path().join("sim"),
        dir.path().join("run.bag"),
        dir.path().join("run.mcap"),
    );
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--duration",
        "6",
        "--seed",
        "5",
        "--bag",
        s(&bag),
        "--mcap",
        s(&mcap),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let cfg = dir.path().join("calib.toml");
    std::fs::write(
        &cfg,
        "[odometry]\nmap_voxel_m = 0.5\nscan_voxel_m = 0.3\ncoarse_voxel_m = 2.0\n[pairs]\ninterval_s = 0.3\nstep_errors = \"map\"\n",
    )
    .unwrap();
    let names = ["lidar_a", "lidar_b", "lidar_c"];
    let run = |tag: &str, spec: &dyn Fn(&str) -> String| {
        let out = dir.path().join(tag);
        let mut args = vec!["calibrate".to_string()];
        for n in names {
            args.push("--lidar".into());
            args.push(format!("{n}={}", spec(n)));
        }
        args.extend(["--config", s(&cfg), "--out", s(&out), "--quiet"].map(String::from));
        let args: Vec<&str> = args.iter().map(|a| a.as_str()).collect();
        let o = lidarcal(&args);
        assert!(o.status.success(), "{tag}: {}", text(&o));
        out
    };
    let folders = run("folders", &|n| s(&sim.join(n)).to_string());
    let from_bag = run("bag", &|n| format!("{}:/{n}/points", s(&bag)));
    let from_mcap = run("mcap", &|n| format!("{}:/{n}/points", s(&mcap)));
    same_files(&folders, &from_bag);
    same_files(&folders, &from_mcap);
    // The bag's tf_static holds the truth.
    let o = lidarcal(&["info", s(&bag)]);
    let t = text(&o);
    assert!(
        t.contains("/tf_static") && t.contains("/lidar_c/points"),
        "{t}"
    );
}

/// A truncated bag: a warning with the count read, and the odometry runs on them; a topic
/// that does not exist lists those there are; a bag without a topic says to name one.
#[test]
fn damaged_bags_and_wrong_topics_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, bag) = (dir.path().join("sim"), dir.path().join("run.bag"));
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--duration",
        "3",
        "--bag",
        s(&bag),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let bytes = std::fs::read(&bag).unwrap();
    let cut = dir.path().join("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let traj = dir.path().join("a.tum");
    let o = lidarcal(&[
        "odometry",
        "--scans",
        &format!("{}:/lidar_a/points", s(&cut)),
        "--out",
        s(&traj),
        "--quiet",
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("cut.bag") && t.contains("truncated") && t.contains("messages"),
        "{t}"
    );
    let o = lidarcal(&["info", s(&cut)]);
    let t = text(&o);
    assert!(
        o.status.success() && t.contains("warning") && t.contains("truncated"),
        "{t}"
    );
    let o = lidarcal(&[
        "odometry",
        "--scans",
        &format!("{}:/front/points", s(&bag)),
        "--out",
        s(&traj),
        "--force",
    ]);
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("/front/points") && t.contains("/lidar_a/points"),
        "{t}"
    );
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("a={}", s(&bag)),
        "--lidar",
        &format!("b={}", s(&bag)),
        "--out",
        s(dir.path()),
    ]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("name the topic"), "{t}");
}

/// A wheeled robot in the hall cannot show the lidars' heights: pairwise and jointly they
/// are held (at zero, reported), and with `--tf-static` at the recording's static transforms.
#[test]
fn tf_static_holds_what_planar_motion_cannot_show() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, bag) = (dir.path().join("sim"), dir.path().join("run.bag"));
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--duration",
        "12",
        "--profile",
        "wheeled",
        "--world",
        "hall",
        "--bag",
        s(&bag),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let cfg = dir.path().join("calib.toml");
    std::fs::write(
        &cfg,
        // Motion alone (the map refinement, which recovers the height from the scans, is off:
        // this is what a prior from /tf_static does where there are no common surfaces).
        "[odometry]\nmap_voxel_m = 0.5\nscan_voxel_m = 0.3\ncoarse_voxel_m = 2.0\n[pairs]\ninterval_s = 0.75\nstep_errors = \"map\"\n[refine]\nenabled = false\n",
    )
    .unwrap();
    let with_map = dir.path().join("map.toml");
    std::fs::write(
        &with_map,
        "[odometry]\nmap_voxel_m = 0.5\nscan_voxel_m = 0.3\ncoarse_voxel_m = 2.0\n[pairs]\ninterval_s = 0.75\nstep_errors = \"map\"\n",
    )
    .unwrap();
    let z_of = |tag: &str, extra: &[&str]| -> Vec<f64> {
        let out = dir.path().join(tag);
        let cfg = if tag == "map" { &with_map } else { &cfg };
        let mut args = vec!["calibrate".to_string()];
        for n in ["lidar_a", "lidar_b", "lidar_c"] {
            args.push("--lidar".into());
            args.push(format!("{n}={}:/{n}/points", s(&bag)));
        }
        args.extend(["--config", s(cfg), "--out", s(&out), "--quiet"].map(String::from));
        args.extend(extra.iter().map(|e| e.to_string()));
        let args: Vec<&str> = args.iter().map(|a| a.as_str()).collect();
        let o = lidarcal(&args);
        let t = text(&o);
        assert!(o.status.success(), "{tag}: {t}");
        // The report names the height in words, for both lidars.
        let report = std::fs::read_to_string(out.join("report.html")).unwrap();
        let words = match tag {
            "plain" => "not determined by the motion: held at the initial guess",
            "tf" => "not determined by the motion: held at the /tf_static value",
            _ => "not determined by the motion, recovered from the map",
        };
        assert_eq!(
            report.matches(words).count(),
            2,
            "{tag}: the report says '{words}' for lidar_b's and lidar_c's z"
        );
        if tag == "map" {
            return Vec::new();
        }
        assert!(t.contains("NOT determined"), "{tag}: {t}");
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap())
                .unwrap();
        r["results"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x["translation_m"][2].as_f64().unwrap())
            .collect()
    };
    // Truth: lidar_b at height 0, lidar_c 0.45 m below lidar_a.
    let held = z_of("plain", &[]);
    assert!(
        held.iter().all(|z| z.abs() < 0.02),
        "held at zero jointly too: {held:?}"
    );
    z_of("map", &[]);
    let tf = z_of("tf", &["--tf-static"]);
    assert!(
        (tf[0] - 0.0).abs() < 0.005 && (tf[1] + 0.45).abs() < 0.005,
        "{tf:?}"
    );
}
