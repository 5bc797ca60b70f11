//! `lidarcal simulate`: a robot with several lidars in a procedural tunnel, written as one scan
//! folder per lidar (PCD with x y z intensity t ring, `timestamps.txt` on that lidar's clock),
//! the true trajectories (TUM) and `truth.json` (every extrinsic in the result.json schema,
//! parent = the first lidar, and every clock offset).

use anyhow::{bail, Context, Result};
use lidarcal_core::{CalibrationResult, Pose};
use lidarcal_io::pointcloud::pcd_write::write_pcd;
use lidarcal_sim::lidar::LidarModel;
use lidarcal_sim::raycast::Caster;
use lidarcal_sim::rig::{simulate, Motion, Profile, RigLidar};
use lidarcal_sim::world::{TunnelParams, World};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One lidar of a simulation config.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarConfig {
    /// Frame name.
    pub name: String,
    /// `vlp16` or `os1-64`.
    pub model: String,
    /// Revolutions per second [Hz].
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Position in the robot frame [m].
    pub translation_m: [f64; 3],
    /// Orientation in the robot frame, quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
    /// Range noise [m].
    #[serde(default = "default_noise")]
    pub range_noise_m: f64,
    /// Probability of a lost return.
    #[serde(default)]
    pub dropout: f64,
    /// Maximum range [m].
    #[serde(default = "default_range")]
    pub max_range_m: f64,
    /// This lidar's clock runs `clock_offset_s` ahead of the first lidar's [s].
    #[serde(default)]
    pub clock_offset_s: f64,
}

fn default_rate() -> f64 {
    10.0
}
fn default_noise() -> f64 {
    0.01
}
fn default_range() -> f64 {
    100.0
}

/// A simulation config (TOML); unknown keys are errors.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Random seed of the world and the noise.
    pub seed: u64,
    /// Simulated time [s].
    pub duration_s: f64,
    /// `legged`, `wheeled` or `handheld`.
    pub profile: String,
    /// Forward speed [m/s].
    pub speed_mps: f64,
    /// Tunnel length [m].
    pub tunnel_length_m: f64,
    /// The lidars; the first is the parent of every extrinsic in truth.json.
    pub lidar: Vec<LidarConfig>,
}

impl Default for SimConfig {
    fn default() -> Self {
        let lidar = |name: &str, t: [f64; 3], q: [f64; 4]| LidarConfig {
            name: name.into(),
            model: "vlp16".into(),
            rate_hz: 10.0,
            translation_m: t,
            rotation_xyzw: q,
            range_noise_m: 0.01,
            dropout: 0.0,
            max_range_m: 100.0,
            clock_offset_s: 0.0,
        };
        Self {
            seed: 1,
            duration_s: 60.0,
            profile: "legged".into(),
            speed_mps: 1.0,
            tunnel_length_m: 120.0,
            // lidar_b: 0.3 m behind and to the left, rolled 20 deg and turned 90 deg.
            lidar: vec![
                lidar("lidar_a", [0.1, 0.0, 0.4], [0.0, 0.0, 0.0, 1.0]),
                lidar(
                    "lidar_b",
                    [-0.3, 0.25, 0.2],
                    [0.1228, 0.1228, 0.6964, 0.6964],
                ),
            ],
        }
    }
}

impl SimConfig {
    /// Read a TOML file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        toml::from_str(&text)
            .with_context(|| format!("{}: not a valid simulation config", path.display()))
    }

    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(Profile, Vec<RigLidar>)> {
        let profile = Profile::from_name(&self.profile).with_context(|| {
            format!(
                "profile: unknown '{}', expected legged, wheeled or handheld",
                self.profile
            )
        })?;
        if !(self.duration_s > 0.0 && self.duration_s.is_finite()) {
            bail!("duration_s must be positive, got {}", self.duration_s);
        }
        if !(self.speed_mps >= 0.0 && self.speed_mps.is_finite()) {
            bail!("speed_mps must be non-negative, got {}", self.speed_mps);
        }
        if !(self.tunnel_length_m >= 10.0 && self.tunnel_length_m.is_finite()) {
            bail!(
                "tunnel_length_m must be at least 10 m (an empty world cannot be scanned), got {}",
                self.tunnel_length_m
            );
        }
        if self.speed_mps * self.duration_s + 7.0 > self.tunnel_length_m {
            bail!("the robot would leave the tunnel: speed_mps x duration_s = {:.1} m but tunnel_length_m = {} (keep 7 m spare)", self.speed_mps * self.duration_s, self.tunnel_length_m);
        }
        if self.lidar.is_empty() {
            bail!("lidar: at least one lidar is needed");
        }
        let mut rig = Vec::new();
        for (i, l) in self.lidar.iter().enumerate() {
            let at = format!("lidar[{i}] ({})", l.name);
            let mut model = match l.model.as_str() {
                "vlp16" => LidarModel::vlp16(),
                "os1-64" => LidarModel::os1_64(),
                m => bail!("{at}.model: unknown '{m}', expected vlp16 or os1-64"),
            };
            for (field, v, ok) in [
                ("rate_hz", l.rate_hz, l.rate_hz > 0.0 && l.rate_hz <= 100.0),
                (
                    "range_noise_m",
                    l.range_noise_m,
                    l.range_noise_m >= 0.0 && l.range_noise_m < 1.0,
                ),
                ("dropout", l.dropout, (0.0..1.0).contains(&l.dropout)),
                ("max_range_m", l.max_range_m, l.max_range_m > 1.0),
            ] {
                if !(ok && v.is_finite()) {
                    bail!("{at}.{field}: {v} is out of range");
                }
            }
            let [x, y, z, w] = l.rotation_xyzw;
            let n = (x * x + y * y + z * z + w * w).sqrt();
            if !((n - 1.0).abs() < 1e-3) {
                bail!("{at}.rotation_xyzw: norm {n:.4}, expected a unit quaternion");
            }
            if l.translation_m.iter().any(|v| !v.is_finite()) {
                bail!("{at}.translation_m: not finite");
            }
            model.rate_hz = l.rate_hz;
            model.range_noise_m = l.range_noise_m;
            model.dropout = l.dropout;
            model.max_range_m = l.max_range_m;
            let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            let [tx, ty, tz] = l.translation_m;
            rig.push(RigLidar {
                name: l.name.clone(),
                robot_from_lidar: Pose::from_parts(Translation3::new(tx, ty, tz), q),
                model,
            });
        }
        Ok((profile, rig))
    }
}

#[derive(Serialize)]
struct TruthLidar {
    name: String,
    clock_offset_s: f64,
    trajectory: String,
    scans: String,
    extrinsic: CalibrationResult,
}

#[derive(Serialize)]
struct Truth {
    parent_frame: String,
    lidars: Vec<TruthLidar>,
    config: SimConfig,
}

/// Run the simulation and write everything under `out`.
pub fn run(config: &SimConfig, out: &Path) -> Result<()> {
    let (profile, rig) = config.validate()?;
    let params = TunnelParams {
        length_m: config.tunnel_length_m,
        ..Default::default()
    };
    let (world, shape) = World::tunnel(&params, config.seed);
    let caster = Caster::new(world);
    let motion = Motion {
        shape: &shape,
        speed_mps: config.speed_mps,
        profile,
        base_height_m: 0.6,
    };
    let runs = simulate(&caster, &motion, &rig, config.duration_s, config.seed);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let parent = rig[0].robot_from_lidar;
    let mut lidars = Vec::new();
    for (run, cfg) in runs.iter().zip(&config.lidar) {
        let dir = out.join(&run.lidar.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let mut stamps = String::new();
        for (k, (t, cloud)) in run.scans.iter().enumerate() {
            let path = dir.join(format!("{k:06}.pcd"));
            std::fs::write(&path, write_pcd(cloud))
                .with_context(|| format!("writing {}", path.display()))?;
            stamps.push_str(&format!("{:.9}\n", t + cfg.clock_offset_s));
        }
        std::fs::write(dir.join("timestamps.txt"), stamps)?;
        let traj = format!("truth_{}.tum", run.lidar.name);
        lidarcal_io::write_tum(&out.join(&traj), &run.truth)?;
        let mut extrinsic = CalibrationResult::new(
            &rig[0].name,
            &run.lidar.name,
            &(parent.inverse() * run.lidar.robot_from_lidar),
            "truth",
        );
        extrinsic.time_offset_s = cfg.clock_offset_s - config.lidar[0].clock_offset_s;
        lidars.push(TruthLidar {
            name: run.lidar.name.clone(),
            clock_offset_s: cfg.clock_offset_s,
            trajectory: traj,
            scans: run.lidar.name.clone(),
            extrinsic,
        });
    }
    let truth = Truth {
        parent_frame: rig[0].name.clone(),
        lidars,
        config: config.clone(),
    };
    std::fs::write(
        out.join("truth.json"),
        serde_json::to_string_pretty(&truth)? + "\n",
    )?;
    Ok(())
}
