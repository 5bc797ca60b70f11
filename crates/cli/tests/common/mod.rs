//! Shared helpers of the end-to-end tests: the real data folder and second-sensor cases.
#![allow(dead_code)]

use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{se3, Pose, Trajectory};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the `lidarcal` binary (`LIDARCAL_BIN` names another, for a long sweep beside a rebuild).
pub fn lidarcal(args: &[&str]) -> Output {
    let bin =
        std::env::var("LIDARCAL_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_lidarcal").into());
    Command::new(bin).args(args).output().expect("run lidarcal")
}

/// Stdout and stderr of a run.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A path as `&str`.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The real data folder (see `lidarcal_testdata`: skipped with a line when absent, a
/// failure when present but incomplete).
pub fn data_dir() -> Option<PathBuf> {
    lidarcal_testdata::dataset(".")
}

/// `n` poses of `traj` at `rate_hz` (nearest stamps) from its start, re-based at the first.
pub fn resample(traj: &Trajectory, n: usize, rate_hz: f64) -> Trajectory {
    let t0 = traj.poses[0].t_s;
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let t = t0 + k as f64 / rate_hz;
        while j + 1 < traj.len()
            && (traj.poses[j + 1].t_s - t).abs() <= (traj.poses[j].t_s - t).abs()
        {
            j += 1;
        }
        // Stamped with the 5 Hz instant: ground truth has gaps, and the same pose picked twice
        // is a motion of zero, not a repeated stamp.
        out.push(StampedPose {
            t_s: t,
            ..traj.poses[j]
        });
    }
    let base = out[0].world_from_sensor.inverse();
    Trajectory {
        poses: out
            .into_iter()
            .map(|p| StampedPose {
                t_s: p.t_s,
                world_from_sensor: base * p.world_from_sensor,
            })
            .collect(),
    }
}

/// `(rotation [rad], translation [m])` error of `est` against `truth`.
pub fn pose_error(est: &Pose, truth: &Pose) -> (f64, f64) {
    let e = se3::log(&(truth.inverse() * est));
    (
        e.fixed_rows::<3>(3).norm(),
        (est.translation.vector - truth.translation.vector).norm(),
    )
}

/// A simulator config: 60 s of the legged robot in the tunnel with two VLP-16s, lidar_b
/// turned 90 deg and 37 ms late, `seed`, and `clock` (more keys of lidar_b's clock) appended.
pub fn two_vlp16_sim(seed: u64, clock: &str) -> String {
    format!(
        r#"seed = {seed}
duration_s = 60.0
profile = "legged"
world = "tunnel"
speed_mps = 1.0

[[body]]
min_m = [-0.45, -0.22, -0.15]
max_m = [0.45, 0.22, 0.15]

[[lidar]]
name = "lidar_a"
model = "vlp16"
translation_m = [0.2, 0.0, 0.75]
rotation_xyzw = [0.0, 0.0, 0.0, 1.0]

[[lidar]]
name = "lidar_b"
model = "vlp16"
translation_m = [-0.3, 0.32, 0.75]
rotation_xyzw = [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
clock_offset_s = 0.037
{clock}
"#
    )
}
