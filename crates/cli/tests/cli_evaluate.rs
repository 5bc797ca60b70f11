//! `lidarcal evaluate` end to end on a simulated run: the truth and the run's result are
//! judged alike, a calibration half a degree or a centimetre off is judged less consistent
//! with a confidence, the curves' minima lie at the truth, the merged map is OctoMap's, and
//! bad input is refused before any work, naming the file and the frame.

mod common;

use common::{lidarcal, s, text};
use std::path::{Path, PathBuf};

/// A simulated 20 s legged run in the tunnel (the demo's rig), calibrated.
fn calibrated(dir: &Path) -> (PathBuf, PathBuf) {
    let sim = dir.join("sim");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--duration",
        "20",
        "--seed",
        "311",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let run = dir.join("run");
    let lidar = |n: &str| format!("{n}={}", s(&sim.join(n)));
    let (a, b, c) = (lidar("lidar_a"), lidar("lidar_b"), lidar("lidar_c"));
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &a,
        "--lidar",
        &b,
        "--lidar",
        &c,
        "--out",
        s(&run),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    (sim, run)
}

/// The truth of `sim` with lidar_b turned 0.5 deg about the reference's y axis and lidar_c
/// moved 1 cm along its z.
fn perturbed_truth(sim: &Path, out: &Path) {
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("truth.json")).unwrap()).unwrap();
    let mut objects = Vec::new();
    for l in t["lidars"].as_array().unwrap() {
        let mut e = l["extrinsic"].clone();
        let name = l["name"].as_str().unwrap();
        if name == "lidar_b" {
            let q: Vec<f64> = e["rotation_xyzw"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[3], q[0], q[1], q[2],
            ));
            let turned = nalgebra::UnitQuaternion::from_scaled_axis(
                nalgebra::Vector3::y() * 0.5f64.to_radians(),
            ) * r;
            let c = turned.coords;
            e["rotation_xyzw"] = serde_json::json!([c.x, c.y, c.z, c.w]);
        }
        if name == "lidar_c" {
            let z = e["translation_m"][2].as_f64().unwrap();
            e["translation_m"][2] = serde_json::json!(z + 0.01);
        }
        objects.push(e);
    }
    std::fs::write(
        out,
        serde_json::to_string_pretty(&serde_json::json!({ "extrinsics": objects })).unwrap(),
    )
    .unwrap();
}

#[test]
fn evaluate_tells_a_perturbed_calibration_from_the_truth_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, run) = calibrated(dir.path());
    let off = dir.path().join("off.json");
    perturbed_truth(&sim, &off);
    let truth = format!("truth={}", s(&sim.join("truth.json")));
    let off_arg = format!("off={}", s(&off));
    let out = dir.path().join("eval");
    let o = lidarcal(&[
        "evaluate",
        "--run",
        s(&run),
        "--candidate",
        &truth,
        "--candidate",
        &off_arg,
        "--sensitivity-about",
        "truth",
        "--out",
        s(&out),
        "--quiet",
    ]);
    let printed = text(&o);
    assert!(o.status.success(), "{printed}");
    for f in ["evaluation.json", "sensitivity.csv", "map.bt", "map.ply"] {
        assert!(out.join(f).is_file(), "{f} written");
    }
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("evaluation.json")).unwrap())
            .unwrap();
    for lidar in ["lidar_b", "lidar_c"] {
        let l = &e["lidars"][lidar];
        let p2p = "point_to_plane_rms_m";
        for c in ["final", "motion", "truth", "off"] {
            let m = &l["candidates"][c]["metrics"];
            for metric in [
                "point_to_plane_rms_m",
                "free_space_conflict_share",
                "coral_nats",
                "entropy_nats",
                "plane_variance_m2",
            ] {
                assert!(m[metric]["value"].is_number(), "{lidar} {c} {metric}: {m}");
                assert_eq!(m[metric]["lower_is_better"], true);
            }
        }
        // The perturbed candidate is worse than the truth, surely.
        let t = l["candidates"]["truth"]["against_final"][p2p]["difference"]
            .as_f64()
            .unwrap();
        let d = &l["candidates"]["off"]["against_final"][p2p];
        assert!(d["difference"].as_f64().unwrap() > t, "{lidar}: {d}");
        assert!(d["confidence"].as_f64().unwrap() >= 0.95, "{lidar}: {d}");
        let words = l["verdicts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect::<Vec<_>>()
            .join("\n");
        assert!(
            words.contains(&format!("off is less consistent than final for {lidar}")),
            "{words}"
        );
        assert!(
            printed.contains(&format!("off is less consistent than final for {lidar}")),
            "{printed}"
        );
        // The curves about the truth are lowest near it on the axes they pin.
        for (axis, limit) in [
            ("x", 0.005),
            ("y", 0.005),
            ("z", 0.005),
            ("roll", 0.1),
            ("pitch", 0.1),
            ("yaw", 0.1),
        ] {
            let c = &l["sensitivity"][axis]["metrics"][p2p];
            assert_eq!(
                l["sensitivity"][axis]["offsets"].as_array().unwrap().len(),
                9
            );
            if c["flat"] == false {
                let m = c["minimum"].as_f64().unwrap();
                assert!(
                    m.abs() <= limit,
                    "{lidar} {axis}: minimum {m} from the truth"
                );
            }
        }
        assert!(
            l["sensitivity"]["offset"]["offsets"]
                .as_array()
                .unwrap()
                .len()
                == 7
        );
    }
    let ply = std::fs::read(out.join("map.ply")).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    let csv = std::fs::read_to_string(out.join("sensitivity.csv")).unwrap();
    assert!(csv.lines().count() > 2 * 7 * 5 * 7);
    // OctoMap's own tool reads the map (bench/setup_octomap.sh installs it).
    match std::process::Command::new("convert_octree")
        .arg(out.join("map.bt"))
        .arg(dir.path().join("map.ot"))
        .output()
    {
        Ok(o) => assert!(o.status.success(), "convert_octree: {}", text(&o)),
        Err(_) => {
            eprintln!("SKIPPED OctoMap's convert_octree: not installed (bench/setup_octomap.sh)")
        }
    }

    // The report: the evaluate table with every candidate, the close-ups of each.
    let report = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(printed.contains("report: "), "{printed}");
    for c in ["final", "motion", "truth", "off"] {
        assert!(
            report.contains(&format!("alt=\"close_top {c}\""))
                && report.contains(&format!("alt=\"close_zoom {c}\"")),
            "the close-ups placed by {c}"
        );
    }
    assert!(report.contains("off is less consistent than final for lidar_b"));
    assert!(!report.contains("src=\"http"), "nothing is fetched");
    // `lidarcal report` writes a run folder's page again (its own, replaced), and refuses a
    // folder without results or one that is not lidarcal's.
    let first = std::fs::read_to_string(run.join("report.html")).unwrap();
    assert!(
        first.contains("alt=\"close_top final\"") && first.contains("alt=\"map_top\""),
        "calibrate's report draws its own pictures"
    );
    assert!(run.join("pictures").join("pictures.json").is_file());
    let o = lidarcal(&["report", s(&run)]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(run.join("report.html")).unwrap(),
        first
    );
    let o = lidarcal(&["report", s(&sim)]);
    assert!(
        !o.status.success() && text(&o).contains("holds no results.json"),
        "{}",
        text(&o)
    );
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    std::fs::copy(run.join("results.json"), empty.join("results.json")).unwrap();
    let o = lidarcal(&["report", s(&empty)]);
    assert!(
        !o.status.success() && text(&o).contains("no output folder of lidarcal's"),
        "{}",
        text(&o)
    );

    // Bad input, each refused before any work with the file and the frame named.
    let refused = |args: &[&str], words: &[&str]| {
        let o = lidarcal(args);
        let t = text(&o);
        assert!(!o.status.success(), "{args:?} ran: {t}");
        for w in words {
            assert!(t.contains(w), "{args:?}: {w:?} not in {t}");
        }
    };
    let stranger = dir.path().join("stranger.json");
    std::fs::write(&stranger, r#"{"parent_frame": "base_link", "child_frame": "velodyne", "translation_m": [0,0,1], "rotation_xyzw": [0,0,0,1]}"#).unwrap();
    let arg = format!("s={}", s(&stranger));
    refused(
        &[
            "evaluate",
            "--run",
            s(&run),
            "--candidate",
            &arg,
            "--out",
            s(&dir.path().join("e1")),
        ],
        &["stranger.json", "lidar_b", "base_link"],
    );
    let urdf = dir.path().join("robot.urdf");
    std::fs::write(&urdf, r#"<robot name="r"><joint name="j" type="fixed"><parent link="lidar_a"/><child link="lidar_b"/><origin xyz="0 0 0" rpy="0 0 0"/></joint></robot>"#).unwrap();
    let arg = format!("u={}", s(&urdf));
    refused(
        &[
            "evaluate",
            "--run",
            s(&run),
            "--candidate",
            &arg,
            "--out",
            s(&dir.path().join("e2")),
        ],
        &["robot.urdf", "lidar_c"],
    );
    let blocker = dir.path().join("a_file");
    std::fs::write(&blocker, "x").unwrap();
    refused(
        &[
            "evaluate",
            "--run",
            s(&run),
            "--out",
            s(&blocker.join("sub")),
        ],
        &["a_file"],
    );
    assert!(
        !dir.path().join("e1").exists() && !dir.path().join("e2").exists(),
        "nothing written"
    );
    // Scans that moved: named, with what to do; --lidar takes the new place.
    let moved = dir.path().join("moved_b");
    std::fs::rename(sim.join("lidar_b"), &moved).unwrap();
    refused(
        &[
            "evaluate",
            "--run",
            s(&run),
            "--out",
            s(&dir.path().join("e3")),
        ],
        &["lidar_b", "--lidar lidar_b="],
    );
    let arg = format!("lidar_b={}", s(&moved));
    let o = lidarcal(&[
        "evaluate",
        "--run",
        s(&run),
        "--lidar",
        &arg,
        "--out",
        s(&dir.path().join("e4")),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // A recording's /tf_static as a candidate (the simulator writes the truth there).
    let bag = dir.path().join("rig.bag");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&dir.path().join("sim_bag")),
        "--duration",
        "1",
        "--seed",
        "311",
        "--bag",
        s(&bag),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let tf = format!("factory={}:/tf_static", s(&bag));
    let out5 = dir.path().join("e5");
    let o = lidarcal(&[
        "evaluate",
        "--run",
        s(&run),
        "--lidar",
        &arg,
        "--candidate",
        &tf,
        "--out",
        s(&out5),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out5.join("evaluation.json")).unwrap())
            .unwrap();
    for lidar in ["lidar_b", "lidar_c"] {
        let t = &e["lidars"][lidar]["candidates"]["factory"]["metrics"]["point_to_plane_rms_m"]
            ["value"];
        assert!(t.is_number(), "{lidar}: {e}");
    }
    // The same folder again: refused without --force.
    refused(
        &[
            "evaluate",
            "--run",
            s(&run),
            "--lidar",
            &arg,
            "--out",
            s(&dir.path().join("e4")),
        ],
        &["--force"],
    );
}
