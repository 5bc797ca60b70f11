//! Clocks that drift apart, end to end: the simulator stamps lidar_b on a clock that gains
//! 400 ppm (24 ms over the minute), and `lidarcal calibrate` on the two scan folders must
//! measure that rate and state the offset where it holds, not one constant that is right
//! only halfway through.

mod common;

use common::{lidarcal, s, text, two_vlp16_sim};
use lidarcal_core::result::CalibrationResult;

#[test]
fn a_clock_that_gains_400_ppm_is_measured_from_the_scans() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.toml");
    std::fs::write(&cfg, two_vlp16_sim(5, "clock_rate_ppm = 400.0")).unwrap();
    let sim = dir.path().join("sim");
    let o = lidarcal(&["simulate", "--out", s(&sim), "--config", s(&cfg)]);
    assert!(o.status.success(), "{}", text(&o));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("truth.json")).unwrap()).unwrap();
    let b = &truth["lidars"][1];
    assert_eq!(b["clock_rate_ppm"].as_f64(), Some(400.0));
    let offset0 = b["extrinsic"]["time_offset_s"].as_f64().unwrap();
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
    assert!(
        said.contains("clock rate") && said.contains("ppm"),
        "{said}"
    );
    let r: CalibrationResult =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    let c = r.clock_rate.expect("the clock rate was tested");
    assert!(c.estimated, "the rate was not estimated: {c:?}\n{said}");
    let z_rate = (c.rate_ppm - 400.0) / c.rate_std_ppm;
    assert!(
        z_rate.abs() < 4.0 && c.rate_std_ppm < 100.0,
        "rate {} ± {} ppm",
        c.rate_ppm,
        c.rate_std_ppm
    );
    // The offset holds at the reference time (a's clock is the simulator's here).
    let true_offset = offset0 + 400e-6 * c.reference_time_s;
    let z_offset = (r.time_offset_s - true_offset) / r.time_offset_std_s;
    assert!(
        z_offset.abs() < 4.0,
        "offset {} ± {} s at {} s, truth {true_offset}",
        r.time_offset_s,
        r.time_offset_std_s,
        c.reference_time_s
    );
    // A constant offset would be 12 ms off at either end; the extrinsic stays right.
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        r.rotation_xyzw[3],
        r.rotation_xyzw[0],
        r.rotation_xyzw[1],
        r.rotation_xyzw[2],
    ));
    let yaw = q.euler_angles().2.to_degrees();
    assert!((yaw - 90.0).abs() < 0.1, "yaw {yaw}");
}
