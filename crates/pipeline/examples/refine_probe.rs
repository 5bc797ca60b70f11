//! A probe of the map-based refinement on a simulated rig: refine one lidar's extrinsic against
//! the reference's maps with the simulator's true trajectories (or the odometry's), from the
//! true extrinsic, and print the map's estimate against the truth per axis. It tells a bias of
//! the map match itself (it stays with the truth's trajectories) from one the odometry's
//! trajectories bring (it goes).
//!
//! `cargo run --release -p lidarcal-pipeline --example refine_probe -- SIM OTHER [RES] [KEY=VALUE ...]`
//!
//! SIM is a `lidarcal simulate --out` folder (scans and truth.json); OTHER the lidar to refine
//! against `lidar_a`; RES, when given, a `calibrate --out` folder whose trajectories replace the
//! truth's (`PROBE_KEEP_TRUTH=reference` or `other` keeps that one's truth); KEY=VALUE set `[refine]` keys (`map_voxel_m=0.3`) or, prefixed `odometry.`, the
//! odometry's.

use lidarcal_core::{Pose, StampedPose, Trajectory, Vec6};
use lidarcal_io::trajectory::read_trajectory;
use lidarcal_odometry::OdometryParams;
use lidarcal_pipeline::source::FolderSource;
use lidarcal_refine::{refine, Clock, RefineParams, Scans};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use std::path::Path;

fn truth(sim: &Path, name: &str) -> (Trajectory, Pose, f64) {
    let text = std::fs::read_to_string(sim.join("truth.json")).expect("truth.json");
    let json: serde_json::Value = serde_json::from_str(&text).expect("truth.json parses");
    let lidar = json["lidars"]
        .as_array()
        .and_then(|l| l.iter().find(|l| l["name"] == name))
        .unwrap_or_else(|| panic!("{name} not in truth.json"));
    let e = &lidar["extrinsic"];
    let v = |k: &str, i: usize| e[k][i].as_f64().expect("number");
    let pose = Pose::from_parts(
        Translation3::new(
            v("translation_m", 0),
            v("translation_m", 1),
            v("translation_m", 2),
        ),
        UnitQuaternion::from_quaternion(Quaternion::new(
            v("rotation_xyzw", 3),
            v("rotation_xyzw", 0),
            v("rotation_xyzw", 1),
            v("rotation_xyzw", 2),
        )),
    );
    let offset = lidar["clock_offset_s"].as_f64().expect("offset");
    let dense = sim.join(format!("truth_{name}_dense.tum"));
    let (traj, _) = read_trajectory(&dense, None, None).expect("dense truth");
    // The truth is on the simulation's clock; the lidar stamps t at t - offset of it.
    let poses = traj
        .poses
        .iter()
        .map(|p| StampedPose {
            t_s: p.t_s + offset,
            world_from_sensor: p.world_from_sensor,
        })
        .collect();
    (Trajectory { poses }, pose, offset)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (sim, other) = (Path::new(&args[0]), args[1].as_str());
    let res = args.get(2).filter(|a| !a.contains('='));
    let mut refine_toml = String::new();
    let mut odometry_toml = String::new();
    for kv in args.iter().skip(2).filter(|a| a.contains('=')) {
        match kv.strip_prefix("odometry.") {
            Some(rest) => odometry_toml += &format!("{rest}\n"),
            None => refine_toml += &format!("{kv}\n"),
        }
    }
    let params: RefineParams = toml::from_str(&refine_toml).expect("refine keys");
    // The demo's odometry voxels, as `calibrate` runs in bench/rig_seeds.py.
    let odometry: OdometryParams = toml::from_str(&format!(
        "map_voxel_m = 0.5\nscan_voxel_m = 0.3\ncoarse_voxel_m = 2.0\n{odometry_toml}"
    ))
    .expect("odometry keys");
    let (mut ref_traj, _, _) = truth(sim, "lidar_a");
    let (mut other_traj, a_from_b, offset) = truth(sim, other);
    if let Some(res) = res {
        let read = |n: &str| read_trajectory(&Path::new(res).join(format!("{n}.tum")), None, None);
        // PROBE_KEEP_TRUTH=reference|other keeps that one's true trajectory.
        let keep = std::env::var("PROBE_KEEP_TRUTH").unwrap_or_default();
        if keep != "reference" {
            ref_traj = read("lidar_a").expect("reference trajectory").0;
        }
        if keep != "other" {
            other_traj = read(other).expect("other trajectory").0;
        }
    }
    let a = FolderSource::open(&sim.join("lidar_a"), None).expect("lidar_a scans");
    let b = FolderSource::open(&sim.join(other), None).expect("other scans");
    let out = refine(
        &Scans {
            source: &a,
            trajectory: &ref_traj,
        },
        &Scans {
            source: &b,
            trajectory: &other_traj,
        },
        (&a_from_b, Clock::constant(offset), &[] as &[Vec6]),
        &odometry,
        &params,
        true,
    )
    .expect("refined");
    let e = lidarcal_core::se3::log(&(a_from_b.inverse() * out.a_from_b));
    let std: Vec<f64> = (0..7)
        .map(|i| out.covariance_with_time[(i, i)].sqrt())
        .collect();
    println!(
        "{other} {} : mm {:+6.2} {:+6.2} {:+6.2} | mdeg {:+6.1} {:+6.1} {:+6.1} | dt ms {:+5.2} | used {} of {} (no match {}, uncovered {}) | std mm {:.2} {:.2} {:.2} mdeg {:.1} {:.1} {:.1}",
        if res.is_some() { "odometry" } else { "truth" },
        1e3 * e[0],
        1e3 * e[1],
        1e3 * e[2],
        e[3].to_degrees() * 1e3,
        e[4].to_degrees() * 1e3,
        e[5].to_degrees() * 1e3,
        1e3 * (out.offset_s - offset),
        out.used,
        out.keyframes,
        out.no_match,
        out.uncovered,
        1e3 * std[0],
        1e3 * std[1],
        1e3 * std[2],
        std[3].to_degrees() * 1e3,
        std[4].to_degrees() * 1e3,
        std[5].to_degrees() * 1e3,
    );
}
