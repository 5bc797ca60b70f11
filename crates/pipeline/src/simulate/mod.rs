//! `lidarcal simulate`: a robot with several lidars in a procedural tunnel, written as one scan
//! folder per lidar (PCD with x y z intensity t ring, `timestamps.txt` on that lidar's clock),
//! the true trajectories (TUM) and `truth.json` (every extrinsic in the result.json schema,
//! parent = the first lidar, and every clock offset).

pub mod config;
mod truth;

pub use config::{BodyBox, LidarConfig, SimConfig};

use crate::error::{write_error, PipelineError};
use lidarcal_core::{CalibrationResult, Pose, Trajectory};
use lidarcal_io::pointcloud::pcd_write::write_pcd;
use lidarcal_sim::lidar::Mount;
use lidarcal_sim::raycast::Caster;
use lidarcal_sim::rig::{simulate_each, Ground, HallGround, Motion};
use lidarcal_sim::world::{TunnelParams, World};
use std::path::{Path, PathBuf};
use truth::{Truth, TruthLidar};

/// One simulated lidar, as written.
pub struct SimLidar {
    /// Frame name.
    pub name: String,
    /// Its scan folder.
    pub scans: PathBuf,
    /// Its true trajectory (`world_from_lidar` at each scan start, on the first lidar's clock).
    pub truth: Trajectory,
    /// `first_lidar_from_lidar`.
    pub parent_from_lidar: Pose,
    /// Its clock runs this far ahead of the first lidar's [s].
    pub clock_offset_s: f64,
    /// Fraction of its rays the robot's body blocks.
    pub blocked_fraction: f64,
}

/// Run the simulation and write everything under `out`.
pub fn run(config: &SimConfig, out: &Path) -> Result<Vec<SimLidar>, PipelineError> {
    let (profile, rig, body) = config.validate()?;
    // Scans left by an earlier run would mix with these (and outnumber the new stamps).
    for l in &config.lidar {
        let dir = out.join(&l.name);
        let stale = std::fs::read_dir(&dir).is_ok_and(|mut entries| {
            entries.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "pcd")))
        });
        if stale {
            return Err(PipelineError::Input(format!("{} already holds scans from an earlier run; give an empty output folder or remove it",
                dir.display())));
        }
    }
    let (world, tunnel, hall);
    let ground: &dyn Ground = if config.world == "hall" {
        let length = config.speed_mps * config.duration_s + 20.0;
        world = World::hall(length as f32, 30.0, 6.0, config.seed);
        hall = HallGround {
            free_half_width_m: 2.0,
        };
        &hall
    } else {
        let params = TunnelParams {
            length_m: config.tunnel_length(),
            ..Default::default()
        };
        let (w, shape) = World::tunnel(&params, config.seed);
        world = w;
        tunnel = shape;
        &tunnel
    };
    let caster = Caster::new(world);
    let motion = Motion {
        ground,
        speed_mps: config.speed_mps,
        profile,
        base_height_m: 0.6,
    };
    std::fs::create_dir_all(out).map_err(|e| write_error(out, e))?;
    let dirs: Vec<PathBuf> = rig.iter().map(|l| out.join(&l.name)).collect();
    for dir in &dirs {
        std::fs::create_dir_all(dir).map_err(|e| write_error(dir, e))?;
    }
    // Each scan goes to disk as soon as it is cast: memory does not grow with the duration.
    let mut stamps = vec![String::new(); rig.len()];
    let mut counts = vec![0usize; rig.len()];
    let truths = simulate_each(
        &caster,
        &motion,
        &rig,
        &body,
        config.duration_s,
        config.seed,
        &mut |l, t, cloud| {
            let path = dirs[l].join(format!("{:06}.pcd", counts[l]));
            counts[l] += 1;
            std::fs::write(&path, write_pcd(&cloud)).map_err(|e| write_error(&path, e))?;
            stamps[l].push_str(&format!("{:.9}\n", t + config.lidar[l].clock_offset_s));
            Ok::<(), PipelineError>(())
        },
    )?;
    let parent = rig[0].robot_from_lidar;
    let mut lidars = Vec::new();
    let mut written = Vec::new();
    for (l, (truth, lidar)) in truths.into_iter().zip(&rig).enumerate() {
        let cfg = &config.lidar[l];
        let dir = dirs[l].clone();
        let stamps_path = dir.join("timestamps.txt");
        std::fs::write(&stamps_path, &stamps[l]).map_err(|e| write_error(&stamps_path, e))?;
        let run = lidarcal_sim::rig::LidarRun {
            lidar: lidar.clone(),
            scans: Vec::new(),
            truth,
        };
        let traj = format!("truth_{}.tum", run.lidar.name);
        lidarcal_io::write_tum(&out.join(&traj), &run.truth)?;
        let parent_from_lidar = parent.inverse() * run.lidar.robot_from_lidar;
        let mut extrinsic =
            CalibrationResult::new(&rig[0].name, &run.lidar.name, &parent_from_lidar, "truth");
        extrinsic.time_offset_s = cfg.clock_offset_s - config.lidar[0].clock_offset_s;
        let blocked_fraction = Mount {
            body: &body,
            robot_from_sensor: run.lidar.robot_from_lidar,
        }
        .blocked_fraction(&run.lidar.model);
        lidars.push(TruthLidar {
            name: run.lidar.name.clone(),
            clock_offset_s: cfg.clock_offset_s,
            blocked_fraction,
            trajectory: traj,
            scans: run.lidar.name.clone(),
            extrinsic,
        });
        written.push(SimLidar {
            name: run.lidar.name.clone(),
            scans: dir,
            truth: run.truth,
            parent_from_lidar,
            clock_offset_s: cfg.clock_offset_s,
            blocked_fraction,
        });
    }
    let truth = Truth {
        parent_frame: rig[0].name.clone(),
        lidars,
        config: config.clone(),
    };
    let path = out.join("truth.json");
    let text = serde_json::to_string_pretty(&truth)
        .map_err(|e| PipelineError::Input(format!("truth.json: {e}")))?;
    std::fs::write(&path, text + "\n").map_err(|e| write_error(&path, e))?;
    Ok(written)
}
