//! A clock that jumps, end to end: the simulator stamps lidar_b on a clock that a time
//! service sets 25 ms ahead 35 s into the minute, and `lidarcal calibrate` on the two scan
//! folders must say that it jumped, when and by how much, and state the offset after it, not
//! one constant between the two or a clock rate that is not there.

mod common;

use common::{lidarcal, s, text, two_vlp16_sim};
use lidarcal_core::result::CalibrationResult;

#[test]
fn a_clock_that_jumps_25_ms_is_found_from_the_scans() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.toml");
    std::fs::write(
        &cfg,
        two_vlp16_sim(6, "clock_jump_ms = 25.0\nclock_jump_at_s = 35.0"),
    )
    .unwrap();
    let sim = dir.path().join("sim");
    let o = lidarcal(&["simulate", "--out", s(&sim), "--config", s(&cfg)]);
    assert!(o.status.success(), "{}", text(&o));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("truth.json")).unwrap()).unwrap();
    let b = &truth["lidars"][1];
    assert_eq!(b["clock_jump_ms"].as_f64(), Some(25.0));
    let before = b["extrinsic"]["time_offset_s"].as_f64().unwrap();
    let after = before + 0.025;
    // The jump's time on a's clock.
    let at = 35.0 + truth["lidars"][0]["clock_offset_s"].as_f64().unwrap();
    let out = dir.path().join("res");
    let o = lidarcal(&[
        "calibrate",
        "--lidar",
        &format!("lidar_a={}", s(&sim.join("lidar_a"))),
        "--lidar",
        &format!("lidar_b={}", s(&sim.join("lidar_b"))),
        "--out",
        s(&out),
        "--quiet",
    ]);
    let said = text(&o);
    assert!(o.status.success(), "{said}");
    assert!(said.contains("clock jump"), "{said}");
    let r: CalibrationResult =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    let j = r
        .clock_jump
        .clone()
        .expect("the clock was tested for a jump");
    assert!(j.estimated, "the jump was not estimated: {j:?}\n{said}");
    let z = (j.size_ms - 25.0) / j.size_std_ms;
    assert!(
        z.abs() < 4.0 && j.size_std_ms < 5.0,
        "jump {} ± {} ms",
        j.size_ms,
        j.size_std_ms
    );
    assert!(
        (j.at_range_s[0] - 0.5..=j.at_range_s[1] + 0.5).contains(&at),
        "jump at {} s, range {:?}, truth {at}",
        j.at_s,
        j.at_range_s
    );
    // No clock rate is read into the jump.
    if let Some(c) = &r.clock_rate {
        assert!(!c.estimated, "a rate was estimated: {c:?}");
    }
    // The offset holds after the jump; the extrinsic stays right.
    let z_offset = (r.time_offset_s - after) / r.time_offset_std_s;
    assert!(
        z_offset.abs() < 4.0,
        "offset {} ± {} s, truth after the jump {after}",
        r.time_offset_s,
        r.time_offset_std_s
    );
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        r.rotation_xyzw[3],
        r.rotation_xyzw[0],
        r.rotation_xyzw[1],
        r.rotation_xyzw[2],
    ));
    let yaw = q.euler_angles().2.to_degrees();
    assert!((yaw - 90.0).abs() < 0.1, "yaw {yaw}");
    let yaml = std::fs::read_to_string(out.join("extrinsics.yaml")).unwrap();
    assert!(yaml.contains("clock_jump_ms"), "{yaml}");
}
