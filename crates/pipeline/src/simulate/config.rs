//! The simulator's config schema (TOML; unknown keys are errors) and its checks, each error
//! naming the field.

use crate::error::PipelineError;
use lidarcal_core::{Pose, Vec3};
use lidarcal_sim::lidar::{Body, LidarModel};
use lidarcal_sim::rig::{MountMotion, MountShift, Profile, RigLidar};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_1_SQRT_2;
use std::path::Path;

/// One lidar of a simulation config: `name` is required, every other field takes its
/// default (a VLP-16 at the robot's origin, level, on the first lidar's clock).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarConfig {
    /// Frame name.
    pub name: String,
    /// `vlp16`, `hdl32`, `os1-64`, `os1-128` or `livox`.
    #[serde(default = "default_model")]
    pub model: String,
    /// Revolutions per second [Hz].
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Position in the robot frame [m].
    #[serde(default)]
    pub translation_m: [f64; 3],
    /// Orientation in the robot frame, quaternion x y z w.
    #[serde(default = "default_rotation")]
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
    /// Points taken at their own firing time as the robot moves (a real lidar's distortion).
    #[serde(default = "default_true")]
    pub motion_distortion: bool,
    /// This lidar's clock runs `clock_offset_s` ahead of the first lidar's [s] at the start.
    #[serde(default)]
    pub clock_offset_s: f64,
    /// And gains this much on true time [parts per million]: a clock nothing disciplines (its
    /// offset grows by `clock_rate_ppm` microseconds a second of the run).
    #[serde(default)]
    pub clock_rate_ppm: f64,
    /// And jumps ahead by this much at `clock_jump_at_s` of the run [ms]: a clock that a time
    /// service sets while recording (negative: back).
    #[serde(default)]
    pub clock_jump_ms: f64,
    /// When the clock jumps, in seconds of the run (with `clock_jump_ms`).
    #[serde(default)]
    pub clock_jump_at_s: f64,
    /// The mount steps at this time of the run [s] (a bracket knocked, a lidar re-seated),
    /// by `mount_shift_translation_m` and `mount_shift_rpy_deg`; none when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount_shift_at_s: Option<f64>,
    /// Where the lidar moves at the step, in the robot's frame [m].
    #[serde(default)]
    pub mount_shift_translation_m: [f64; 3],
    /// How it turns at the step about its own axes, roll pitch yaw [deg].
    #[serde(default)]
    pub mount_shift_rpy_deg: [f64; 3],
    /// The mount turns slowly from the start of the run at this rate [deg/min] (a mount that
    /// creeps as it warms) ...
    #[serde(default)]
    pub mount_creep_deg_per_min: f64,
    /// ... about this axis of the lidar's own frame (normalised).
    #[serde(default = "default_creep_axis")]
    pub mount_creep_axis: [f64; 3],
}

fn default_creep_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

fn default_true() -> bool {
    true
}
fn default_model() -> String {
    "vlp16".into()
}
fn default_rotation() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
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

/// A box of the robot's body, which blocks the lidars' view.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyBox {
    /// Minimum corner in the robot frame [m].
    pub min_m: [f64; 3],
    /// Maximum corner in the robot frame [m].
    pub max_m: [f64; 3],
}

/// A simulation config (TOML); unknown keys are errors. Every field takes its default
/// (`lidarcal simulate --print-config` prints them): without `[[lidar]]` tables the demo's
/// three lidars; without `[[body]]` tables no body.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Random seed of the world and the noise.
    pub seed: u64,
    /// Simulated time [s].
    pub duration_s: f64,
    /// `legged`, `wheeled`, `handheld`, `figure8-ramp`, `parked` (standing still) or
    /// `straight` (a steady drive along the centreline with gentle steering corrections).
    pub profile: String,
    /// `tunnel` (underground, ramps, cross-cuts, rubble) or `hall` (flat, pillars).
    #[serde(default = "default_world")]
    pub world: String,
    /// Mean forward speed [m/s].
    pub speed_mps: f64,
    /// Tunnel length [m]; absent: fitted to the run (see [`SimConfig::tunnel_length`]; the
    /// hall is always as long as the run needs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tunnel_length_m: Option<f64>,
    /// The tunnel's mean half-width [m]; absent: 3 m (a mine drift). A narrow drift (1-1.5 m)
    /// is what a config fitted to wide spaces fails in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tunnel_half_width_m: Option<f64>,
    /// The tunnel's mean height [m]; absent: 4 m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tunnel_height_m: Option<f64>,
    /// Radius of the ventilation duct high on the right of the vault [m]; absent: 0.3 m; 0:
    /// none. It hangs at a fixed place in the cross-section, so in a low drift it comes down to
    /// the lidars' height where the vault dips.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tunnel_duct_radius_m: Option<f64>,
    /// The robot's body (none when absent).
    #[serde(default)]
    pub body: Vec<BodyBox>,
    /// The lidars; the first is the parent of every extrinsic in truth.json.
    pub lidar: Vec<LidarConfig>,
}

fn default_world() -> String {
    "tunnel".into()
}

impl Default for SimConfig {
    fn default() -> Self {
        let lidar = |name: &str, model: &str, t: [f64; 3], q: [f64; 4], clock: f64| LidarConfig {
            name: name.into(),
            model: model.into(),
            rate_hz: 10.0,
            translation_m: t,
            rotation_xyzw: q,
            range_noise_m: 0.01,
            dropout: 0.0,
            max_range_m: 100.0,
            clock_offset_s: clock,
            clock_rate_ppm: 0.0,
            clock_jump_ms: 0.0,
            clock_jump_at_s: 0.0,
            mount_shift_at_s: None,
            mount_shift_translation_m: [0.0; 3],
            mount_shift_rpy_deg: [0.0; 3],
            mount_creep_deg_per_min: 0.0,
            mount_creep_axis: default_creep_axis(),
            motion_distortion: true,
        };
        Self {
            seed: 1,
            duration_s: 60.0,
            profile: "legged".into(),
            world: default_world(),
            speed_mps: 1.0,
            tunnel_length_m: None,
            tunnel_half_width_m: None,
            tunnel_height_m: None,
            tunnel_duct_radius_m: None,
            // A legged robot's trunk, and a payload case beside lidar_b that blocks part of
            // its view (lidar_a sits on a mast above it all).
            body: vec![
                BodyBox {
                    min_m: [-0.45, -0.22, -0.15],
                    max_m: [0.45, 0.22, 0.15],
                },
                BodyBox {
                    min_m: [-0.45, -0.05, 0.15],
                    max_m: [0.1, 0.24, 0.6],
                },
                BodyBox {
                    min_m: [-0.6, 0.0, 0.6],
                    max_m: [-0.15, 0.25, 0.95],
                },
            ],
            // lidar_b: behind and to the left, at lidar_a's height, turned 90 deg to look left,
            // beside the payload case that blocks its view to the right: the same sensor and
            // mount as lidar_a but for the occlusion, so that the two can be compared; its
            // clock (stamped by a driver on the host) 37 ms late. lidar_c: an OS1-64 at the
            // front of the trunk, pitched 8.6 deg down, on its own clock 120 ms early.
            lidar: vec![
                lidar(
                    "lidar_a",
                    "vlp16",
                    [0.2, 0.0, 0.75],
                    [0.0, 0.0, 0.0, 1.0],
                    0.0,
                ),
                lidar(
                    "lidar_b",
                    "vlp16",
                    [-0.3, 0.32, 0.75],
                    [0.0, 0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2],
                    0.037,
                ),
                lidar(
                    "lidar_c",
                    "os1-64",
                    [0.5, 0.0, 0.3],
                    [0.0, 0.074_929_71, 0.0, 0.997_188_8],
                    -0.12,
                ),
            ],
        }
    }
}

/// Longest simulated run taken [s] (an hour of scans is tens of gigabytes on disk).
const MAX_SIM_DURATION_S: f64 = 3600.0;
/// Most lidars a simulated rig takes.
const MAX_SIM_LIDARS: usize = 32;
/// The robot must end this far from the tunnel's end [m].
const TUNNEL_SPARE_M: f64 = 7.0;
/// A tunnel fitted to the run is at least this long [m] (the demo's world).
const MIN_TUNNEL_M: f64 = 120.0;
/// ... and this much longer than the path [m].
const FITTED_SPARE_M: f64 = 20.0;

impl SimConfig {
    /// The tunnel's length: as given, or fitted to the run (at least 120 m, and 20 m longer
    /// than `speed_mps x duration_s`).
    pub fn tunnel_length(&self) -> f64 {
        self.tunnel_length_m
            .unwrap_or_else(|| MIN_TUNNEL_M.max(self.speed_mps * self.duration_s + FITTED_SPARE_M))
    }

    /// Read a TOML file.
    pub fn read(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|source| lidarcal_io::IoError::Open {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parse a config's text (`path` for messages); [`SimConfig::validate`] checks it once
    /// the command line's overrides are applied.
    pub fn parse(path: &Path, text: &str) -> Result<Self, PipelineError> {
        toml::from_str(text).map_err(|e| PipelineError::Config {
            path: path.to_path_buf(),
            what: "simulation config",
            message: e.to_string(),
        })
    }

    /// Check every field; the error names it.
    pub fn validate(&self) -> Result<(Profile, Vec<RigLidar>, Body), PipelineError> {
        let profile = Profile::from_name(&self.profile).ok_or_else(|| {
            PipelineError::Input(format!(
                "profile: unknown '{}', expected legged, wheeled, handheld, figure8-ramp, parked or straight",
                self.profile
            ))
        })?;
        if !matches!(self.world.as_str(), "tunnel" | "hall") {
            return Err(PipelineError::Input(format!(
                "world: unknown '{}', expected tunnel or hall",
                self.world
            )));
        }
        let body = self.body()?;
        self.check_run()?;
        if self.lidar.is_empty() {
            return Err(PipelineError::Input(
                "lidar: at least one lidar is needed".into(),
            ));
        }
        if self.lidar.len() > MAX_SIM_LIDARS {
            return Err(PipelineError::Input(format!(
                "lidar: at most {MAX_SIM_LIDARS} lidars, got {}",
                self.lidar.len()
            )));
        }
        let rig = self
            .lidar
            .iter()
            .enumerate()
            .map(|(i, l)| self.rig_lidar(i, l))
            .collect::<Result<Vec<_>, _>>()?;
        for l in &rig {
            let p = l.robot_from_lidar.translation.vector;
            if body
                .boxes
                .iter()
                .any(|(lo, hi)| (0..3).all(|k| lo[k] < p[k] && p[k] < hi[k]))
            {
                return Err(PipelineError::Input(format!(
                    "lidar {}: translation_m lies inside a body box; it would see nothing",
                    l.name
                )));
            }
        }
        Ok((profile, rig, body))
    }

    /// The body's boxes, each with its minimum below its maximum on every axis.
    fn body(&self) -> Result<Body, PipelineError> {
        let mut body = Body::default();
        for (i, b) in self.body.iter().enumerate() {
            let ok = (0..3).all(|k| {
                b.min_m[k].is_finite() && b.max_m[k].is_finite() && b.min_m[k] < b.max_m[k]
            });
            if !ok {
                return Err(PipelineError::Input(format!(
                    "body[{i}]: min_m must be below max_m on every axis, got {:?} .. {:?}",
                    b.min_m, b.max_m
                )));
            }
            body.boxes.push((Vec3::from(b.min_m), Vec3::from(b.max_m)));
        }
        Ok(body)
    }

    /// The run's duration, speed and world sizes in their ranges.
    fn check_run(&self) -> Result<(), PipelineError> {
        if !(self.duration_s > 0.0 && self.duration_s <= MAX_SIM_DURATION_S) {
            return Err(PipelineError::Input(format!(
                "duration_s must be positive and at most {MAX_SIM_DURATION_S} s, got {}",
                self.duration_s
            )));
        }
        if !(self.speed_mps >= 0.0 && self.speed_mps <= 20.0) {
            return Err(PipelineError::Input(format!(
                "speed_mps must be between 0 and 20 m/s, got {}",
                self.speed_mps
            )));
        }
        if let Some(length) = self.tunnel_length_m {
            if !(length >= 10.0 && length.is_finite()) {
                return Err(PipelineError::Input(format!(
                    "tunnel_length_m must be at least 10 m (an empty world cannot be scanned), got {length}"
                )));
            }
            if self.world == "tunnel" && self.speed_mps * self.duration_s + TUNNEL_SPARE_M > length
            {
                return Err(PipelineError::Input(format!("the robot would leave the tunnel: speed_mps x duration_s = {:.1} m but tunnel_length_m = {length} (keep {TUNNEL_SPARE_M} m spare; leave tunnel_length_m out to fit the tunnel to the run)", self.speed_mps * self.duration_s)));
            }
        }
        for (key, value, least) in [
            ("tunnel_half_width_m", self.tunnel_half_width_m, 0.8),
            ("tunnel_height_m", self.tunnel_height_m, 1.8),
        ] {
            if let Some(v) = value {
                if !(v >= least && v <= 50.0) {
                    return Err(PipelineError::Input(format!(
                        "{key} must be between {least} m (room for the robot) and 50 m, got {v}"
                    )));
                }
            }
        }
        if let Some(r) = self.tunnel_duct_radius_m {
            if !(0.0..=1.0).contains(&r) {
                return Err(PipelineError::Input(format!(
                    "tunnel_duct_radius_m must be between 0 (none) and 1 m, got {r}"
                )));
            }
        }
        Ok(())
    }

    /// Lidar `i`'s fields in their ranges, as the simulator's lidar.
    fn rig_lidar(&self, i: usize, l: &LidarConfig) -> Result<RigLidar, PipelineError> {
        let at = format!("lidar[{i}] ({})", l.name.escape_debug());
        lidarcal_core::check_name(&l.name)
            .map_err(|e| PipelineError::Input(format!("{at}.name: {e}")))?;
        if self.lidar[..i].iter().any(|o| o.name == l.name) {
            return Err(PipelineError::Input(format!(
                "{at}.name: two lidars are named '{}'; each needs its own name (its scans go to a folder of that name)",
                l.name
            )));
        }
        let Some(mut model) = LidarModel::from_name(&l.model) else {
            return Err(PipelineError::Input(format!(
                "{at}.model: unknown '{}', expected vlp16, hdl32, os1-64, os1-128 or livox",
                l.model
            )));
        };
        for (field, v, ok) in [
            ("rate_hz", l.rate_hz, l.rate_hz > 0.0 && l.rate_hz <= 100.0),
            (
                "range_noise_m",
                l.range_noise_m,
                l.range_noise_m >= 0.0 && l.range_noise_m < 1.0,
            ),
            ("dropout", l.dropout, (0.0..1.0).contains(&l.dropout)),
            (
                "max_range_m",
                l.max_range_m,
                l.max_range_m > 1.0 && l.max_range_m <= 1000.0,
            ),
            (
                "clock_rate_ppm",
                l.clock_rate_ppm,
                l.clock_rate_ppm.abs() <= 10_000.0,
            ),
            (
                "clock_jump_ms",
                l.clock_jump_ms,
                l.clock_jump_ms.abs() <= 60_000.0,
            ),
            (
                "clock_jump_at_s",
                l.clock_jump_at_s,
                l.clock_jump_at_s >= 0.0,
            ),
        ] {
            if !(ok && v.is_finite()) {
                return Err(PipelineError::Input(format!(
                    "{at}.{field}: {v} is out of range"
                )));
            }
        }
        let [x, y, z, w] = l.rotation_xyzw;
        let n = (x * x + y * y + z * z + w * w).sqrt();
        if !((n - 1.0).abs() < 1e-3) {
            return Err(PipelineError::Input(format!(
                "{at}.rotation_xyzw: norm {n:.4}, expected a unit quaternion"
            )));
        }
        if l.translation_m.iter().any(|v| !(v.abs() <= 100.0)) {
            return Err(PipelineError::Input(format!(
                "{at}.translation_m: {:?} is out of range (each axis within 100 m of the robot's origin)",
                l.translation_m
            )));
        }
        let mount = self.mount_of(&at, l)?;
        model.rate_hz = l.rate_hz;
        model.range_noise_m = l.range_noise_m;
        model.dropout = l.dropout;
        model.max_range_m = l.max_range_m;
        model.motion_distortion = l.motion_distortion;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let [tx, ty, tz] = l.translation_m;
        Ok(RigLidar {
            name: l.name.clone(),
            robot_from_lidar: Pose::from_parts(Translation3::new(tx, ty, tz), q),
            mount,
            model,
        })
    }

    /// Lidar `l`'s mount motion, its fields in their ranges (`at` names the lidar).
    fn mount_of(&self, at: &str, l: &LidarConfig) -> Result<MountMotion, PipelineError> {
        let bad =
            |field: &str, what: String| Err(PipelineError::Input(format!("{at}.{field}: {what}")));
        let t = l.mount_shift_translation_m;
        if t.iter().any(|v| !(v.abs() <= MAX_MOUNT_SHIFT_M)) {
            return bad(
                "mount_shift_translation_m",
                format!("{t:?} is out of range (each axis within {MAX_MOUNT_SHIFT_M} m)"),
            );
        }
        let r = l.mount_shift_rpy_deg;
        if r.iter().any(|v| !(v.abs() <= MAX_MOUNT_TURN_DEG)) {
            return bad(
                "mount_shift_rpy_deg",
                format!("{r:?} is out of range (each angle within {MAX_MOUNT_TURN_DEG} deg)"),
            );
        }
        let shift = match l.mount_shift_at_s {
            None if t != [0.0; 3] || r != [0.0; 3] => {
                return bad(
                    "mount_shift_at_s",
                    "missing: mount_shift_translation_m or mount_shift_rpy_deg need the time of the step".into(),
                )
            }
            None => None,
            Some(at_s) if !(at_s >= 0.0 && at_s <= self.duration_s) => {
                return bad(
                    "mount_shift_at_s",
                    format!("{at_s} is outside the run (0 to duration_s = {} s)", self.duration_s),
                )
            }
            Some(at_s) => Some(MountShift {
                at_s,
                translation_m: Vec3::from(t),
                rotation: UnitQuaternion::from_euler_angles(
                    r[0].to_radians(),
                    r[1].to_radians(),
                    r[2].to_radians(),
                ),
            }),
        };
        let c = l.mount_creep_deg_per_min;
        if !(c.abs() <= MAX_MOUNT_CREEP_DEG_PER_MIN) {
            return bad(
                "mount_creep_deg_per_min",
                format!("{c} is out of range (within {MAX_MOUNT_CREEP_DEG_PER_MIN} deg/min)"),
            );
        }
        let axis = Vec3::from(l.mount_creep_axis);
        if !(axis.norm() > 1e-6 && axis.norm().is_finite()) {
            return bad(
                "mount_creep_axis",
                format!("{:?} is not a direction", l.mount_creep_axis),
            );
        }
        Ok(MountMotion {
            shift,
            creep_rad_per_s: c.to_radians() / 60.0,
            creep_axis: axis.normalize(),
        })
    }
}

/// A mount's step moves it at most this far per axis [m] ...
const MAX_MOUNT_SHIFT_M: f64 = 1.0;
/// ... and turns it at most this much per angle [deg].
const MAX_MOUNT_TURN_DEG: f64 = 45.0;
/// A mount creeps at most this fast [deg/min].
const MAX_MOUNT_CREEP_DEG_PER_MIN: f64 = 10.0;
