//! A mount that moves, end to end: the simulator knocks lidar_b's mount by 1 degree 27 s into
//! a minute's walk, and `lidarcal calibrate` on the two scan folders must say that it moved,
//! when and by how much, and give the mount after the knock as its result (the one before in
//! `mount_change`), not a blend of the two; on the same walk without the knock it must say the
//! mount is stable, with the smallest change it would have found.

mod common;

use common::{lidarcal, s, text, two_vlp16_sim};
use lidarcal_core::result::CalibrationResult;
use lidarcal_core::Pose;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};

fn pose(v: &serde_json::Value) -> Pose {
    let t: Vec<f64> = (0..3)
        .map(|i| v["translation_m"][i].as_f64().unwrap())
        .collect();
    let q: Vec<f64> = (0..4)
        .map(|i| v["rotation_xyzw"][i].as_f64().unwrap())
        .collect();
    Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

/// Rotation [deg] and translation [mm] between two poses.
fn apart(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        a.rotation.angle_to(&b.rotation).to_degrees(),
        1e3 * (a.translation.vector - b.translation.vector).norm(),
    )
}

/// Simulate (with `extra` in lidar_b's section) and calibrate; the folders' parent, the truth
/// and what calibrate printed.
fn run(dir: &std::path::Path, extra: &str) -> (serde_json::Value, String) {
    let cfg = dir.join("sim.toml");
    std::fs::write(&cfg, two_vlp16_sim(31, extra)).unwrap();
    let sim = dir.join("sim");
    let o = lidarcal(&["simulate", "--out", s(&sim), "--config", s(&cfg)]);
    assert!(o.status.success(), "{}", text(&o));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("truth.json")).unwrap()).unwrap();
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("lidar_a={}", s(&sim.join("lidar_a"))),
        "--lidar",
        &format!("lidar_b={}", s(&sim.join("lidar_b"))),
        "--out",
        s(&dir.join("res")),
        "--quiet",
    ]);
    let said = text(&o);
    assert!(o.status.success(), "{said}");
    (truth, said)
}

#[test]
fn a_knocked_mount_is_found_and_the_result_is_the_mount_after_it() {
    let dir = tempfile::tempdir().unwrap();
    let (truth, said) = run(
        dir.path(),
        "mount_shift_at_s = 27.0\nmount_shift_rpy_deg = [0.55, -0.5, 0.65]",
    );
    let m = &truth["lidars"][1]["mount"];
    let (before_truth, after_truth) = (pose(&m["before_shift"]), pose(&m["after_shift"]));
    assert!((apart(&before_truth, &after_truth).0 - 1.0).abs() < 0.05);
    assert!(said.contains("the mount changed at"), "{said}");
    assert!(said.contains("mount            CHANGED"), "{said}");
    let res = dir.path().join("res");
    let r: CalibrationResult =
        serde_json::from_str(&std::fs::read_to_string(res.join("result.json")).unwrap()).unwrap();
    let c = r.mount_change.clone().expect("the change is in the result");
    assert!((c.at_s - 27.0).abs() < 5.0, "at {} s", c.at_s);
    assert!(
        c.at_range_s[0] - 1.0 <= 27.0 && 27.0 <= c.at_range_s[1] + 1.0,
        "{:?}",
        c.at_range_s
    );
    let after = r.parent_from_child().unwrap();
    let (rot, mm) = apart(&after, &after_truth);
    assert!(rot < 0.1 && mm < 6.0, "after: {rot} deg, {mm} mm");
    let before = pose(&serde_json::to_value(&c.before).unwrap());
    let (rot, mm) = apart(&before, &before_truth);
    assert!(rot < 0.1 && mm < 6.0, "before: {rot} deg, {mm} mm");
    let turned = c
        .rotation_change_deg
        .iter()
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    assert!((turned - 1.0).abs() < 0.1, "turned {turned} deg");
    assert!(
        c.moved.iter().any(|a| a.starts_with("rotation")),
        "{:?}",
        c.moved
    );
    // No blend's warning that the stated uncertainty covers the halves' difference.
    assert!(!said.contains("the pairs before and after"), "{said}");
    // The robot files hold the mount after the change.
    let yaml = std::fs::read_to_string(res.join("extrinsics.yaml")).unwrap();
    let t = after.translation.vector;
    assert!(yaml.contains(&format!("{:.6}", t.x)[..7]), "{yaml}");
    // windows.csv: a row a window, the knock in the sequence.
    let csv = std::fs::read_to_string(res.join("windows.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(rows.len() >= 4, "{csv}");
    assert!(csv.starts_with("lidar,start_s,end_s,x_m"), "{csv}");
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["windows"]["lidars"][0]["changed"], true);
    // The report says when and by how much in words, and marks the change in the plots of
    // the extrinsic over time (one a component, with the mounts before and after).
    let report = std::fs::read_to_string(res.join("report.html")).unwrap();
    let words = format!("The mount changed at {:.1} s", c.at_s);
    assert!(report.contains(&words), "{words}");
    assert!(
        report.contains(&format!("({turned:.3} deg in all)")),
        "how far, in words"
    );
    let over_time = &report[report.find("<section id=\"over-time\">").unwrap()..];
    let over_time = &over_time[..over_time.find("</section>").unwrap()];
    assert_eq!(
        over_time.matches("<svg").count(),
        7,
        "x y z roll pitch yaw offset"
    );
    assert_eq!(
        over_time.matches(">\nchange\n</text>").count(),
        7,
        "the change marked in each plot"
    );
    // `evaluate` judges the part after the change, where the result holds, and says so.
    let ev = dir.path().join("ev");
    let o = lidarcal(&["evaluate", "--run", s(&res), "--out", s(&ev), "--quiet"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let words = format!(
        "lidar_b's mount changed at {:.1} s: the windows and the merged map are taken from {:.1} s on",
        c.at_s, c.at_range_s[1]
    );
    assert!(t.contains(&words), "{t}");
}

#[test]
fn a_mount_that_stays_put_is_stable_with_the_smallest_change_it_would_have_found() {
    let dir = tempfile::tempdir().unwrap();
    let (_, said) = run(dir.path(), "");
    assert!(!said.contains("the mount changed"), "{said}");
    assert!(said.contains("mount            stable over"), "{said}");
    let res = dir.path().join("res");
    let r: CalibrationResult =
        serde_json::from_str(&std::fs::read_to_string(res.join("result.json")).unwrap()).unwrap();
    assert!(r.mount_change.is_none());
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("results.json")).unwrap()).unwrap();
    let test = &results["windows"]["lidars"][0]["test"];
    assert!(test["statistic"].as_f64().unwrap() < test["threshold"].as_f64().unwrap());
    let report = std::fs::read_to_string(res.join("report.html")).unwrap();
    assert!(report.contains("The mount stayed put over"));
    assert!(!report.contains(">\nchange\n</text>"));
    // A knock of 1 degree would have been found about every axis.
    for i in 0..3 {
        let d = test["detectable_rotation_deg"][i].as_f64().unwrap();
        assert!(d > 0.0 && d < 1.0, "{test}");
    }
}
