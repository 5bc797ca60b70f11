//! `lidarcal simulate`: a robot with several lidars in a procedural tunnel, written as one scan
//! folder per lidar (PCD with x y z intensity t ring, `timestamps.txt` on that lidar's clock),
//! the true trajectories (TUM) and `truth.json` (every extrinsic in the result.json schema,
//! parent = the first lidar, and every clock offset).

pub mod config;
mod truth;

pub use config::{BodyBox, LidarConfig, SimConfig};

use crate::error::{write_error, PipelineError};
use crate::output::{check_output_file, resolved, OutputFolder};
use lidarcal_bag::write::{encode, schema, McapWriter, Ros1Writer};
use lidarcal_bag::Encoding;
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
    /// `first_lidar_from_lidar` at the end of the run (a mount that moved: the one a
    /// calibration should end with).
    pub parent_from_lidar: Pose,
    /// Its clock runs this far ahead of the first lidar's [s].
    pub clock_offset_s: f64,
    /// Fraction of its rays the robot's body blocks.
    pub blocked_fraction: f64,
}

/// Recordings of the run besides the scan folders.
#[derive(Clone, Debug, Default)]
pub struct Recordings {
    /// A ROS1 bag: `/NAME/points` (PointCloud2, header stamps on each lidar's clock) and
    /// `/tf_static` (the true extrinsics from the first lidar).
    pub ros1: Option<PathBuf>,
    /// The same as MCAP with ROS2 CDR messages.
    pub mcap: Option<PathBuf>,
}

impl Recordings {
    fn any(&self) -> bool {
        self.ros1.is_some() || self.mcap.is_some()
    }
}

/// Run the simulation and write everything under `out` (a new or empty folder).
pub fn run(config: &SimConfig, out: &Path) -> Result<Vec<SimLidar>, PipelineError> {
    run_with(config, out, &Recordings::default(), false)
}

/// Nanoseconds of a stamp as the scan folder writes it (`{:.9}`), so that the bag's stamp
/// and the folder's are the same number.
fn stamp_ns(text: &str) -> i64 {
    let (int, frac) = text.split_once('.').unwrap_or((text, "0"));
    let negative = int.starts_with('-');
    let i: i64 = int.trim_start_matches('-').parse().unwrap_or(0);
    let f: i64 = format!("{frac:0<9}")[..9].parse().unwrap_or(0);
    let ns = i * 1_000_000_000 + f;
    if negative {
        -ns
    } else {
        ns
    }
}

/// Run the simulation and write everything under `out`, and the recordings asked for. With
/// recordings every clock starts late enough that no stamp is negative (ROS1 time is
/// unsigned): the clock offsets between lidars are unchanged, `truth.json` says each
/// lidar's clock against the robot's. `out` is claimed as an [`OutputFolder`] (`force`
/// removes an earlier run's outputs first); a recording that exists is replaced only with
/// `force`.
pub fn run_with(
    config: &SimConfig,
    out: &Path,
    recordings: &Recordings,
    force: bool,
) -> Result<Vec<SimLidar>, PipelineError> {
    config.validate()?;
    // A recording inside the output folder is one of its outputs; one elsewhere is a file
    // of the user's, replaced only with `force`.
    let out_resolved = resolved(out);
    let inside = |p: &Path| {
        resolved(p)
            .strip_prefix(&out_resolved)
            .ok()
            .map(|r| r.to_string_lossy().into_owned())
    };
    for (flag, p) in [("--bag", &recordings.ros1), ("--mcap", &recordings.mcap)] {
        if let Some(p) = p {
            if inside(p).is_none() {
                check_output_file(flag, p, force, &[])?;
            }
        }
    }
    let mut folder = OutputFolder::claim(out, "simulate", force, &[])?;
    let mut mine = |p: &Option<PathBuf>| -> Result<Option<PathBuf>, PipelineError> {
        match p {
            Some(p) => match inside(p) {
                Some(rel) => folder.file(&rel).map(Some),
                None => Ok(Some(p.clone())),
            },
            None => Ok(None),
        }
    };
    let recordings = Recordings {
        ros1: mine(&recordings.ros1)?,
        mcap: mine(&recordings.mcap)?,
    };
    let lidars = simulate_into(config, &mut folder, "", &recordings)?;
    folder.finish()?;
    Ok(lidars)
}

/// [`run_with`] into `folder`, every output's name prefixed by `prefix` (`""`, or a
/// subfolder such as `"sim/"`).
pub fn simulate_into(
    config: &SimConfig,
    folder: &mut OutputFolder,
    prefix: &str,
    recordings: &Recordings,
) -> Result<Vec<SimLidar>, PipelineError> {
    let (profile, rig, body) = config.validate()?;
    let (world, ground) = world_of(config);
    let caster = Caster::new(world);
    let motion = Motion {
        ground: ground.as_dyn(),
        speed_mps: config.speed_mps,
        profile,
        base_height_m: 0.6,
    };
    let dirs: Vec<PathBuf> = rig
        .iter()
        .map(|l| folder.folder(&format!("{prefix}{}", l.name)))
        .collect::<Result<_, _>>()?;
    // Each scan goes to disk as soon as it is cast: memory does not grow with the duration.
    let mut stamps = vec![String::new(); rig.len()];
    let mut counts = vec![0usize; rig.len()];
    let clock_start_s = if recordings.any() {
        config
            .lidar
            .iter()
            .map(|l| -l.clock_offset_s)
            .fold(0.0f64, f64::max)
    } else {
        0.0
    };
    let mut writers = recorders(recordings, &rig, clock_start_s)?;
    let truths = simulate_each(
        &caster,
        &motion,
        &rig,
        &body,
        config.duration_s,
        config.seed,
        &mut |l, t, cloud| {
            // The lidar's folder is new (claimed above): its scans are written without the
            // manifest's checks, one file each.
            let path = dirs[l].join(format!("{:06}.pcd", counts[l]));
            counts[l] += 1;
            write_new(&path, &write_pcd(&cloud))?;
            let stamp = stamp_of(&config.lidar[l], t, clock_start_s);
            writers.scan(l, stamp_ns(&stamp), &rig[l].name, &cloud)?;
            stamps[l].push_str(&stamp);
            stamps[l].push('\n');
            Ok::<(), PipelineError>(())
        },
    )?;
    writers.finish()?;
    let (lidars, written) = write_truths(
        (config, &rig, &body, &motion),
        truths,
        (folder, prefix, &dirs, &stamps),
        clock_start_s,
    )?;
    let truth = Truth {
        parent_frame: rig[0].name.clone(),
        lidars,
        config: config.clone(),
    };
    let text = serde_json::to_string_pretty(&truth)
        .map_err(|e| PipelineError::Input(format!("truth.json: {e}")))?;
    folder.write(&format!("{prefix}truth.json"), (text + "\n").as_bytes())?;
    Ok(written)
}

/// The simulated world and the ground the robot moves on.
enum SimGround {
    Tunnel(Box<lidarcal_sim::world::TunnelShape>),
    Hall(HallGround),
}

impl SimGround {
    fn as_dyn(&self) -> &dyn Ground {
        match self {
            SimGround::Tunnel(t) => t.as_ref(),
            SimGround::Hall(h) => h,
        }
    }
}

/// The world of `config`: a parking hall, or a tunnel of its sizes (fitted to the run when
/// its length is not given).
fn world_of(config: &SimConfig) -> (World, SimGround) {
    if config.world == "hall" {
        let length = config.speed_mps * config.duration_s + 20.0;
        let world = World::hall(length as f32, 30.0, 6.0, config.seed);
        let hall = HallGround {
            free_half_width_m: 2.0,
        };
        return (world, SimGround::Hall(hall));
    }
    let defaults = TunnelParams::default();
    let params = TunnelParams {
        length_m: config.tunnel_length(),
        half_width_m: config.tunnel_half_width_m.unwrap_or(defaults.half_width_m),
        height_m: config.tunnel_height_m.unwrap_or(defaults.height_m),
        duct_radius_m: config
            .tunnel_duct_radius_m
            .unwrap_or(defaults.duct_radius_m),
        ..defaults
    };
    let (world, shape) = World::tunnel(&params, config.seed);
    (world, SimGround::Tunnel(Box::new(shape)))
}

/// A scan's stamp on its lidar's clock at simulation time `t` [s]: offset, drift and jump,
/// every clock started `clock_start_s` late.
fn stamp_of(clock: &config::LidarConfig, t: f64, clock_start_s: f64) -> String {
    let drift = clock.clock_rate_ppm * 1e-6 * t;
    let jump = if t >= clock.clock_jump_at_s {
        clock.clock_jump_ms * 1e-3
    } else {
        0.0
    };
    format!(
        "{:.9}",
        t + clock.clock_offset_s + drift + jump + clock_start_s
    )
}

/// Each lidar's stamps and true trajectories (at scan starts and dense), and its entry of
/// `truth.json`.
#[allow(clippy::type_complexity)]
fn write_truths(
    (config, rig, body, motion): (
        &SimConfig,
        &[lidarcal_sim::rig::RigLidar],
        &lidarcal_sim::lidar::Body,
        &Motion,
    ),
    truths: Vec<Trajectory>,
    (folder, prefix, dirs, stamps): (&mut OutputFolder, &str, &[PathBuf], &[String]),
    clock_start_s: f64,
) -> Result<(Vec<TruthLidar>, Vec<SimLidar>), PipelineError> {
    let parent = rig[0].robot_from_lidar;
    let mut lidars = Vec::new();
    let mut written = Vec::new();
    for (l, (truth, lidar)) in truths.into_iter().zip(rig).enumerate() {
        let cfg = &config.lidar[l];
        let dir = dirs[l].clone();
        write_new(&dir.join("timestamps.txt"), stamps[l].as_bytes())?;
        let run = lidarcal_sim::rig::LidarRun {
            lidar: lidar.clone(),
            scans: Vec::new(),
            truth,
        };
        let traj = format!("truth_{}.tum", run.lidar.name);
        lidarcal_io::write_tum(&folder.file(&format!("{prefix}{traj}"))?, &run.truth)?;
        // The same truth ten times a scan period, for poses at other instants than the scan
        // starts (an odometry's sweep middles): interpolating the per-scan truth there errs by
        // a fifth of a legged gait's 2 Hz bounce.
        let dense = dense_truth(motion, lidar, config.duration_s);
        let dense_path = folder.file(&format!("{prefix}truth_{}_dense.tum", run.lidar.name))?;
        lidarcal_io::write_tum(&dense_path, &dense)?;
        let parent_from_lidar = parent.inverse() * run.lidar.robot_from_lidar;
        let mut extrinsic =
            CalibrationResult::new(&rig[0].name, &run.lidar.name, &parent_from_lidar, "truth");
        extrinsic.time_offset_s = cfg.clock_offset_s - config.lidar[0].clock_offset_s;
        let blocked_fraction = Mount {
            body,
            robot_from_sensor: run.lidar.robot_from_lidar,
        }
        .blocked_fraction(&run.lidar.model);
        lidars.push(TruthLidar {
            name: run.lidar.name.clone(),
            clock_offset_s: cfg.clock_offset_s + clock_start_s,
            clock_rate_ppm: cfg.clock_rate_ppm - config.lidar[0].clock_rate_ppm,
            clock_jump_ms: cfg.clock_jump_ms,
            clock_jump_at_s: cfg.clock_jump_at_s,
            blocked_fraction,
            trajectory: traj,
            scans: run.lidar.name.clone(),
            extrinsic,
            mount: truth::truth_mount(&rig[0], lidar, config.duration_s),
        });
        let end = config.duration_s;
        written.push(SimLidar {
            name: run.lidar.name.clone(),
            scans: dir,
            truth: run.truth,
            parent_from_lidar: rig[0].robot_from_lidar_at(end).inverse()
                * run.lidar.robot_from_lidar_at(end),
            clock_offset_s: cfg.clock_offset_s + clock_start_s,
            blocked_fraction,
        });
    }
    Ok((lidars, written))
}

/// Write a new file (never over an existing one).
fn write_new(path: &Path, bytes: &[u8]) -> Result<(), PipelineError> {
    use std::io::Write;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .and_then(|mut f| f.write_all(bytes))
        .map_err(|e| write_error(path, e))
}

/// The bag writers of a run.
struct Recorders {
    ros1: Option<(Ros1Writer, Vec<u32>)>,
    mcap: Option<(McapWriter, Vec<u16>)>,
}

fn recorders(
    r: &Recordings,
    rig: &[lidarcal_sim::rig::RigLidar],
    clock_start_s: f64,
) -> Result<Recorders, PipelineError> {
    let parent = rig[0].robot_from_lidar;
    let transforms: Vec<(String, String, Pose)> = rig[1..]
        .iter()
        .map(|l| {
            (
                rig[0].name.clone(),
                l.name.clone(),
                parent.inverse() * l.robot_from_lidar,
            )
        })
        .collect();
    let tf_ns = stamp_ns(&format!("{clock_start_s:.9}"));
    let mut out = Recorders {
        ros1: None,
        mcap: None,
    };
    if let Some(path) = &r.ros1 {
        let mut w = Ros1Writer::create(path)?;
        let tf = w.add_topic("/tf_static", schema::TF_MESSAGE);
        let ids = rig
            .iter()
            .map(|l| w.add_topic(&format!("/{}/points", l.name), schema::POINTCLOUD2))
            .collect();
        w.write(
            tf,
            tf_ns,
            &encode::tf_message(Encoding::Ros1, tf_ns, &transforms),
        )?;
        out.ros1 = Some((w, ids));
    }
    if let Some(path) = &r.mcap {
        let mut w = McapWriter::create(path)?;
        let tf = w.add_topic("/tf_static", schema::TF_MESSAGE)?;
        let ids = rig
            .iter()
            .map(|l| w.add_topic(&format!("/{}/points", l.name), schema::POINTCLOUD2))
            .collect::<Result<Vec<_>, _>>()?;
        w.write(
            tf,
            tf_ns,
            &encode::tf_message(Encoding::Cdr, tf_ns, &transforms),
        )?;
        out.mcap = Some((w, ids));
    }
    Ok(out)
}

impl Recorders {
    fn scan(
        &mut self,
        l: usize,
        stamp_ns: i64,
        frame: &str,
        cloud: &lidarcal_core::PointCloud,
    ) -> Result<(), PipelineError> {
        if let Some((w, ids)) = &mut self.ros1 {
            w.write(
                ids[l],
                stamp_ns,
                &encode::pointcloud2(Encoding::Ros1, stamp_ns, frame, cloud),
            )?;
        }
        if let Some((w, ids)) = &mut self.mcap {
            w.write(
                ids[l],
                stamp_ns,
                &encode::pointcloud2(Encoding::Cdr, stamp_ns, frame, cloud),
            )?;
        }
        Ok(())
    }

    fn finish(self) -> Result<(), PipelineError> {
        if let Some((w, _)) = self.ros1 {
            w.finish()?;
        }
        if let Some((w, _)) = self.mcap {
            w.finish()?;
        }
        Ok(())
    }
}

/// Samples of the true trajectory per scan period in `truth_<name>_dense.tum`.
const DENSE_TRUTH_PER_SCAN: usize = 10;

/// The lidar's true trajectory at [`DENSE_TRUTH_PER_SCAN`] samples a scan period.
fn dense_truth(
    motion: &Motion,
    lidar: &lidarcal_sim::rig::RigLidar,
    duration_s: f64,
) -> lidarcal_core::Trajectory {
    let dt = 1.0 / (lidar.model.rate_hz * DENSE_TRUTH_PER_SCAN as f64);
    let n = (duration_s / dt).floor() as usize + 1;
    lidarcal_core::Trajectory {
        poses: (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                lidarcal_core::StampedPose {
                    t_s: t,
                    world_from_sensor: motion.pose(t) * lidar.robot_from_lidar_at(t),
                }
            })
            .collect(),
    }
}
