//! The files `calibrate` writes: `results.json` (every lidar in the `result.json` schema, the
//! joint covariance), `result.json` for a pair, each lidar's trajectory and covariances, the
//! effective config, a log, and files a robot loads: `extrinsics.yaml`, a URDF `<joint>` per
//! lidar, and the ROS 2 `static_transform_publisher` command line per lidar. `snapshot`
//! writes `snapshot.json` and the same robot files.

use crate::config::Config;
use crate::error::PipelineError;
use crate::output::OutputFolder;
use crate::rig::RigCalibration;
use lidarcal_core::CalibrationResult;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `results.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigResults {
    /// The reference lidar (every result's parent).
    pub reference: String,
    /// Every lidar, the reference first.
    pub lidars: Vec<String>,
    /// Every lidar but the reference against it.
    pub results: Vec<CalibrationResult>,
    /// The joint estimate (three or more lidars).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint: Option<JointJson>,
    /// Every pairwise estimate (each lidar against the reference, then every other pair).
    pub pairwise: Vec<CalibrationResult>,
    /// What the run read, so that its folder can be evaluated later without repeating it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<RunInputs>,
    /// Each lidar's extrinsic over sliding windows and the test of a change of its mount.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub windows: Option<crate::rig::window::json::WindowsJson>,
    /// What to look at: each lidar's clock correlation curve and motion pairs' residuals.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub evidence: Vec<crate::evidence::EvidenceJson>,
    /// The run's warnings (the terminal's), each a sentence saying what to do.
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// A run's inputs on record: each lidar's source, the command line and the effective config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInputs {
    /// Each lidar's source, the reference first.
    pub lidars: Vec<InputJson>,
    /// The command line that ran (empty when a library call made the run).
    pub command: Vec<String>,
    /// The effective config tree, as `config.toml` holds it (what `--config` takes back).
    pub config_toml: String,
}

/// One lidar's source in `results.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputJson {
    /// The lidar's name.
    pub name: String,
    /// `scans` (a folder), `trajectory` (a file) or `recording` (a topic of a bag or MCAP).
    pub kind: String,
    /// The folder, file or recording.
    pub path: PathBuf,
    /// The recording's topic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    /// Which stamps of a recording: `header` or `receive`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamps: Option<String>,
    /// A trajectory's times file (KITTI).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times: Option<PathBuf>,
    /// A trajectory's motion covariance file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<PathBuf>,
}

impl InputJson {
    /// The record of `lidar`.
    pub fn of(lidar: &crate::rig::LidarInput) -> Self {
        use crate::rig::LidarSource;
        let mut out = Self {
            name: lidar.name.clone(),
            kind: String::new(),
            path: PathBuf::new(),
            topic: None,
            stamps: None,
            times: None,
            covariance: None,
        };
        match &lidar.source {
            LidarSource::Scans(dir) => {
                out.kind = "scans".into();
                out.path = dir.clone();
            }
            LidarSource::Trajectory(t) => {
                out.kind = "trajectory".into();
                out.path = t.trajectory.clone();
                out.times = t.times.clone();
                out.covariance = t.covariance.clone();
            }
            LidarSource::Recording {
                path,
                topic,
                stamps,
            } => {
                out.kind = "recording".into();
                out.path = path.clone();
                out.topic = Some(topic.clone());
                out.stamps = Some(stamp_name(*stamps).into());
            }
        }
        out
    }
}

/// The joint estimate's covariance in `results.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointJson {
    /// The row (and column) names: `lidar_b.x`, ... `lidar_b.dt`, `lidar_c.x`, ...
    pub order: Vec<String>,
    /// Covariance of every non-reference lidar's right perturbation (x y z rx ry rz, in its own
    /// axes) and clock offset.
    pub covariance: Vec<Vec<f64>>,
    /// Weighted squared disagreement of the pairwise estimates at the joint one.
    pub cost: f64,
    /// Its degrees of freedom (7 per pair beyond a spanning tree).
    pub degrees_of_freedom: usize,
    /// How far the pairwise estimates are from closing each loop reference -> i -> j (the joint
    /// estimate closes every loop exactly).
    pub pairwise_loops: Vec<LoopJson>,
}

/// The loop error `X_0i X_ij X_0j^-1` of three pairwise estimates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopJson {
    /// The three lidars, the reference first.
    pub lidars: [String; 3],
    /// Rotation of the loop [deg].
    pub rotation_deg: f64,
    /// Translation of the loop [m].
    pub translation_m: f64,
    /// Clock offsets around the loop, `d_0i + d_ij - d_0j` [s].
    pub time_offset_s: f64,
}

/// Every loop reference -> i -> j of the pairwise estimates.
pub fn pairwise_loops(rig: &RigCalibration) -> Vec<LoopJson> {
    let find = |i: usize, j: usize| {
        rig.pairwise
            .iter()
            .find(|p| p.i == i && p.j == j)
            .map(|p| (p.calibration.solution.a_from_b, p.calibration.time.offset_s))
    };
    let n = rig.names.len();
    (1..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter_map(|(i, j)| {
            let ((x0i, d0i), (xij, dij), (x0j, d0j)) = (find(0, i)?, find(i, j)?, find(0, j)?);
            let e = x0i * xij * x0j.inverse();
            Some(LoopJson {
                lidars: [
                    rig.names[0].clone(),
                    rig.names[i].clone(),
                    rig.names[j].clone(),
                ],
                rotation_deg: e.rotation.angle().to_degrees(),
                translation_m: e.translation.vector.norm(),
                time_offset_s: d0i + dij - d0j,
            })
        })
        .collect()
}

/// The files a robot loads: `extrinsics.yaml`, a URDF `<joint>` per lidar and the ROS 2
/// `static_transform_publisher` command lines, for `results` (each a lidar in `reference`).
fn write_robot_files(
    dir: &mut OutputFolder,
    reference: &str,
    results: &[CalibrationResult],
    files: &mut Vec<PathBuf>,
) -> Result<(), PipelineError> {
    if let Some((r, field)) = results
        .iter()
        .find_map(|r| r.non_finite_field().map(|f| (r, f)))
    {
        return Err(PipelineError::Input(format!(
            "the estimate of {} in {} is not finite ({field}); no robot file is written",
            r.child_frame, r.parent_frame
        )));
    }
    let yaml = ExtrinsicsYaml {
        reference: reference.to_string(),
        extrinsics: results.iter().map(ExtrinsicYaml::of).collect(),
    };
    let yaml_text = serde_norway::to_string(&yaml)
        .map_err(|e| PipelineError::Input(format!("cannot write extrinsics.yaml: {e}")))?;
    files.push(dir.write("extrinsics.yaml", format!("# lidarcal extrinsics: each child_frame in parent_frame (see README, 'Outputs')\n{yaml_text}").as_bytes())?);
    let mut commands = String::from("#!/bin/sh\n# ROS 2: publish each lidar's extrinsic as a static transform (one process per line)\n");
    for r in results {
        files.push(dir.write(
            &format!("{}.urdf.xml", r.child_frame),
            urdf_joint(r).as_bytes(),
        )?);
        commands.push_str(&static_transform_command(r));
        commands.push_str(" &\n");
    }
    commands.push_str("wait\n");
    files.push(dir.write("static_transforms.sh", commands.as_bytes())?);
    Ok(())
}

/// `snapshot.json`: what `lidarcal snapshot` found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SnapshotJson {
    /// The reference lidar (every result's parent).
    pub reference: String,
    /// Every lidar, the reference first.
    pub lidars: Vec<String>,
    /// Every lidar but the reference, the scenes combined (`result.json` schema; method
    /// `snapshot`).
    pub results: Vec<CalibrationResult>,
    /// Every lidar's match in every scene that registered.
    pub scenes: Vec<SceneJson>,
    /// What the run read: each scene's scans, the command line and the effective config.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<SnapshotInputs>,
}

/// A snapshot run's inputs on record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SnapshotInputs {
    /// Each scene: its label and every lidar's scan (`kind` `file` or `recording`).
    pub scenes: Vec<(String, Vec<InputJson>)>,
    /// The command line that ran.
    pub command: Vec<String>,
    /// The effective config tree, as `config.toml` holds it.
    pub config_toml: String,
}

impl InputJson {
    /// The record of lidar `name`'s scan `scan` of a scene.
    pub fn of_scan(name: &str, scan: &crate::snapshot::SnapshotScan) -> Self {
        use crate::snapshot::SnapshotScan;
        let (kind, path, topic, stamps) = match scan {
            SnapshotScan::File(p) => ("file", p.clone(), None, None),
            SnapshotScan::Topic {
                path,
                topic,
                stamps,
            } => (
                "recording",
                path.clone(),
                Some(topic.clone()),
                Some(stamp_name(*stamps).to_string()),
            ),
        };
        Self {
            name: name.to_string(),
            kind: kind.into(),
            path,
            topic,
            stamps,
            times: None,
            covariance: None,
        }
    }
}

/// A stamp convention's name in the records.
fn stamp_name(s: crate::recording::StampSource) -> &'static str {
    match s {
        crate::recording::StampSource::Header => "header",
        crate::recording::StampSource::Receive => "receive",
    }
}

/// One lidar's match in one scene in `snapshot.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneJson {
    /// The lidar.
    pub lidar: String,
    /// The scene.
    pub scene: String,
    /// The lidar's origin in the reference's frame, from this scene [m].
    pub translation_m: [f64; 3],
    /// Its orientation, quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
    /// Share of the lidar's downsampled points on the reference's surfaces.
    pub matched_fraction: f64,
    /// The same for the best match of another pose, if any.
    pub runner_up_fraction: Option<f64>,
    /// Why the scene was left out of the combined estimate, if it was.
    pub left_out: Option<String>,
}

/// Write what `lidarcal snapshot` found into `dir`: `snapshot.json`, the robot's files (as
/// [`write_rig`] writes them) and the effective config.
pub fn write_snapshots(
    dir: &mut OutputFolder,
    (cal, scenes_read): (
        &crate::snapshot::SnapshotCalibration,
        &[crate::snapshot::SnapshotScene],
    ),
    config: &Config,
    command: &[String],
) -> Result<Vec<PathBuf>, PipelineError> {
    let mut files = Vec::new();
    let toml = toml::to_string(config)
        .map_err(|e| PipelineError::Input(format!("cannot write the config: {e}")))?;
    let inputs = SnapshotInputs {
        scenes: scenes_read
            .iter()
            .map(|s| {
                let scans = cal.names.iter().zip(&s.scans);
                let scans = scans.map(|(n, scan)| InputJson::of_scan(n, scan)).collect();
                (s.label.clone(), scans)
            })
            .collect(),
        command: command.to_vec(),
        config_toml: toml.clone(),
    };
    let scenes = cal
        .lidars
        .iter()
        .flat_map(|l| {
            l.scenes.iter().map(move |s| {
                let t = s.a_from_b.translation.vector;
                let q = s.a_from_b.rotation;
                SceneJson {
                    lidar: l.name.clone(),
                    scene: s.scene.clone(),
                    translation_m: [t.x, t.y, t.z],
                    rotation_xyzw: [q.i, q.j, q.k, q.w],
                    matched_fraction: s.matched_fraction,
                    runner_up_fraction: s.runner_up_fraction,
                    left_out: s.left_out.clone(),
                }
            })
        })
        .collect();
    let out = SnapshotJson {
        reference: cal.names[0].clone(),
        lidars: cal.names.clone(),
        results: cal.results.clone(),
        scenes,
        inputs: Some(inputs),
    };
    files.push(dir.write("snapshot.json", json(&out).as_bytes())?);
    write_robot_files(dir, &cal.names[0], &cal.results, &mut files)?;
    files.push(
        dir.write(
            "config.toml",
            format!(
            "# the effective config of this run (lidarcal snapshot --config takes it back)\n{toml}"
        )
            .as_bytes(),
        )?,
    );
    Ok(files)
}

/// `extrinsics.yaml`: what a robot's launch files load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExtrinsicsYaml {
    /// The reference lidar.
    pub reference: String,
    /// One entry per non-reference lidar.
    pub extrinsics: Vec<ExtrinsicYaml>,
}

/// One lidar in `extrinsics.yaml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExtrinsicYaml {
    /// Parent frame (the reference).
    pub parent_frame: String,
    /// Child frame (this lidar).
    pub child_frame: String,
    /// Child origin in the parent frame [m]: x, y, z.
    pub translation: [f64; 3],
    /// Child orientation in the parent frame: quaternion x, y, z, w.
    pub rotation_xyzw: [f64; 4],
    /// The same rotation as roll, pitch, yaw [deg] (R = Rz(yaw) Ry(pitch) Rx(roll)).
    pub rotation_rpy_deg: [f64; 3],
    /// Row-major 6x6 covariance as a ROS `PoseWithCovariance` carries it: x y z rot_x rot_y
    /// rot_z in the parent frame.
    pub covariance_ros: Vec<f64>,
    /// b's clock offset [s]: a stamp t of this lidar was taken at t - offset on the
    /// reference's clock.
    pub time_offset_s: f64,
    /// Its standard deviation [s].
    pub time_offset_std_s: f64,
    /// When the two clocks ran at different rates (estimated; see `clock_rate` in
    /// `result.json`), the offset at the reference's time `t` is `time_offset_s + 1e-6 *
    /// clock_rate_ppm * (t - clock_reference_time_s)`; absent for one constant offset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_rate_ppm: Option<f64>,
    /// The reference's time at which `time_offset_s` holds [s] (with `clock_rate_ppm`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_reference_time_s: Option<f64>,
    /// When this lidar's clock jumped during the recording (estimated; see `clock_jump` in
    /// `result.json`): how far ahead [ms]. `time_offset_s` holds after the jump; before it the
    /// offset was `time_offset_s - clock_jump_ms / 1000`. Absent without a jump.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_jump_ms: Option<f64>,
    /// The reference's time of the jump [s] (with `clock_jump_ms`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_jump_at_s: Option<f64>,
    /// Directions the motion did not determine (labels), if any.
    pub undetermined: Vec<String>,
}

impl ExtrinsicYaml {
    fn of(r: &CalibrationResult) -> Self {
        Self {
            parent_frame: r.parent_frame.clone(),
            child_frame: r.child_frame.clone(),
            translation: r.translation_m,
            rotation_xyzw: r.rotation_xyzw,
            rotation_rpy_deg: r.rotation_rpy_deg,
            covariance_ros: r.covariance_ros.iter().flatten().copied().collect(),
            time_offset_s: r.time_offset_s,
            time_offset_std_s: r.time_offset_std_s,
            clock_rate_ppm: estimated_rate(r).map(|c| c.rate_ppm),
            clock_reference_time_s: estimated_rate(r).map(|c| c.reference_time_s),
            clock_jump_ms: estimated_jump(r).map(|j| j.size_ms),
            clock_jump_at_s: estimated_jump(r).map(|j| j.at_s),
            undetermined: r
                .observability
                .unobservable
                .iter()
                .map(|d| d.label.clone())
                .collect(),
        }
    }
}

/// The clock rate of `r`, when it was estimated (not one constant offset).
fn estimated_rate(r: &CalibrationResult) -> Option<&lidarcal_core::result::ClockRateJson> {
    r.clock_rate.as_ref().filter(|c| c.estimated)
}

/// The clock jump of `r`, when it was estimated.
fn estimated_jump(r: &CalibrationResult) -> Option<&lidarcal_core::result::ClockJumpJson> {
    r.clock_jump.as_ref().filter(|j| j.estimated)
}

/// A URDF fixed `<joint>` placing the child's link in the parent's (rpy in radians, fixed
/// axes: R = Rz(yaw) Ry(pitch) Rx(roll), URDF's convention).
pub fn urdf_joint(r: &CalibrationResult) -> String {
    let [x, y, z] = r.translation_m;
    let [roll, pitch, yaw] = r.rotation_rpy_deg.map(f64::to_radians);
    format!(
        "<!-- lidarcal: {child} in {parent}; clock offset {d} s{drift}{jump} (a stamp t of {child} was taken at t - offset on {parent}'s clock) -->\n<joint name=\"{parent}_to_{child}\" type=\"fixed\">\n  <parent link=\"{parent}\"/>\n  <child link=\"{child}\"/>\n  <origin xyz=\"{x} {y} {z}\" rpy=\"{roll} {pitch} {yaw}\"/>\n</joint>\n",
        parent = r.parent_frame,
        child = r.child_frame,
        d = r.time_offset_s,
        drift = estimated_rate(r).map_or(String::new(), |c| format!(
            " at {} s, moving by {:+} ppm",
            c.reference_time_s, c.rate_ppm
        )),
        jump = estimated_jump(r).map_or(String::new(), |j| format!(
            ", after its clock jumped {:+} ms at {} s",
            j.size_ms, j.at_s
        ))
    )
}

/// The ROS 2 command line that publishes the extrinsic as a static transform.
pub fn static_transform_command(r: &CalibrationResult) -> String {
    let [x, y, z] = r.translation_m;
    let [qx, qy, qz, qw] = r.rotation_xyzw;
    format!(
        "ros2 run tf2_ros static_transform_publisher --x {x} --y {y} --z {z} --qx {qx} --qy {qy} --qz {qz} --qw {qw} --frame-id {} --child-frame-id {}",
        r.parent_frame, r.child_frame
    )
}

fn json<T: Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).expect("plain data serialises") + "\n"
}

/// The results as `results.json` holds them.
pub fn rig_results(rig: &RigCalibration, config: &Config) -> RigResults {
    let method = config.handeye.method.name();
    let pairwise = rig
        .pairwise
        .iter()
        .map(|p| {
            let c = &p.calibration;
            crate::result::to_result(&c.solution, &c.time, method, &c.diagnostics)
        })
        .collect();
    let joint = rig.joint.as_ref().map(|e| {
        let order = rig.names[1..]
            .iter()
            .flat_map(|n| ["x", "y", "z", "rx", "ry", "rz", "dt"].map(|c| format!("{n}.{c}")))
            .collect();
        let c = &e.covariance;
        let n = rig.names.len();
        JointJson {
            order,
            covariance: (0..c.nrows())
                .map(|r| (0..c.ncols()).map(|k| c[(r, k)]).collect())
                .collect(),
            cost: e.cost,
            degrees_of_freedom: 7 * (rig.pairwise.len() + 1 - n),
            pairwise_loops: pairwise_loops(rig),
        }
    });
    RigResults {
        reference: rig.names[0].clone(),
        lidars: rig.names.clone(),
        results: rig.results.clone(),
        joint,
        pairwise,
        inputs: None,
        windows: rig
            .windows
            .as_ref()
            .map(crate::rig::window::json::WindowsJson::of),
        evidence: crate::evidence::evidence(rig, config),
        warnings: rig
            .diagnostics
            .warnings_only()
            .map(|w| w.message())
            .collect(),
    }
}

/// Write every output of `calibrate` into the claimed folder `dir`, `command` (the command
/// line that ran) on record in `results.json`; returns the files written.
pub fn write_rig(
    dir: &mut OutputFolder,
    rig: &RigCalibration,
    config: &Config,
    command: &[String],
) -> Result<Vec<PathBuf>, PipelineError> {
    let mut files = Vec::new();
    let mut results = rig_results(rig, config);
    let toml = toml::to_string(config)
        .map_err(|e| PipelineError::Input(format!("cannot write the config: {e}")))?;
    results.inputs = Some(RunInputs {
        lidars: rig.inputs.iter().map(InputJson::of).collect(),
        command: command.to_vec(),
        config_toml: toml.clone(),
    });
    files.push(dir.write("results.json", json(&results).as_bytes())?);
    if let Some(w) = &results.windows {
        let csv = crate::rig::window::json::windows_csv(w);
        files.push(dir.write("windows.csv", csv.as_bytes())?);
    }
    if rig.results.len() == 1 {
        files.push(dir.write("result.json", json(&rig.results[0]).as_bytes())?);
    }
    for (name, track) in rig.names.iter().zip(&rig.tracks) {
        let tum = dir.file(&format!("{name}.tum"))?;
        lidarcal_io::write_tum(&tum, &track.trajectory)?;
        files.push(tum);
        if let Some((_, rows)) = &track.covariances {
            let cov = dir.file(&format!("{name}.cov"))?;
            lidarcal_io::covariance::write_covariances(&cov, rows)?;
            files.push(cov);
        }
    }
    files.push(dir.write("config.toml", format!("# the effective config of this run (lidarcal calibrate --config takes it back)\n{toml}").as_bytes())?);
    write_robot_files(dir, &rig.names[0], &rig.results, &mut files)?;
    let mut log = String::from("# lidarcal calibrate: stage timings [s], warnings and notices\n");
    for (stage, seconds) in &rig.timings {
        log.push_str(&format!("{seconds:9.3}  {stage}\n"));
    }
    for w in rig.diagnostics.iter() {
        let level = match w.level() {
            crate::diagnostics::Level::Warning => "warning",
            crate::diagnostics::Level::Notice => "notice",
        };
        log.push_str(&format!("{level}: {}\n", w.message()));
    }
    files.push(dir.write("log.txt", log.as_bytes())?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{se3, Vec6};

    fn result() -> CalibrationResult {
        let pose = se3::exp(&Vec6::new(0.31, -0.72, 0.05, 0.3, -2.9, 1.1));
        let mut r = CalibrationResult::new("lidar_a", "lidar_b", &pose, "mle");
        r.time_offset_s = 0.0371234567;
        r
    }

    /// The URDF joint and the static transform command give back the pose to 1e-9.
    #[test]
    fn robot_files_parse_back_to_the_result() {
        let r = result();
        let pose = r.parent_from_child().unwrap();
        let urdf = urdf_joint(&r);
        let xml = format!("<robot>{urdf}</robot>");
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let joint = doc.descendants().find(|n| n.has_tag_name("joint")).unwrap();
        assert_eq!(joint.attribute("type"), Some("fixed"));
        let child = |tag: &str, attr: &str| {
            joint
                .children()
                .find(|n| n.has_tag_name(tag))
                .and_then(|n| n.attribute(attr))
                .unwrap()
                .to_string()
        };
        assert_eq!(child("parent", "link"), "lidar_a");
        assert_eq!(child("child", "link"), "lidar_b");
        let nums =
            |s: String| -> Vec<f64> { s.split_whitespace().map(|v| v.parse().unwrap()).collect() };
        let xyz = nums(child("origin", "xyz"));
        let rpy = nums(child("origin", "rpy"));
        let back = nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        assert!(back.angle_to(&pose.rotation) < 1e-9);
        assert!(
            (nalgebra::Vector3::new(xyz[0], xyz[1], xyz[2]) - pose.translation.vector).norm()
                < 1e-9
        );
        let cmd = static_transform_command(&r);
        let words: Vec<&str> = cmd.split_whitespace().collect();
        let arg = |k: &str| words[words.iter().position(|w| *w == k).unwrap() + 1];
        let f = |k: &str| arg(k).parse::<f64>().unwrap();
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f("--qw"),
            f("--qx"),
            f("--qy"),
            f("--qz"),
        ));
        assert!(q.angle_to(&pose.rotation) < 1e-9);
        assert!(
            (nalgebra::Vector3::new(f("--x"), f("--y"), f("--z")) - pose.translation.vector).norm()
                < 1e-9
        );
        assert_eq!(
            (arg("--frame-id"), arg("--child-frame-id")),
            ("lidar_a", "lidar_b")
        );
    }

    #[test]
    fn extrinsics_yaml_parses_back() {
        let r = result();
        let yaml = ExtrinsicsYaml {
            reference: "lidar_a".into(),
            extrinsics: vec![ExtrinsicYaml::of(&r)],
        };
        let text = serde_norway::to_string(&yaml).unwrap();
        let back: ExtrinsicsYaml = serde_norway::from_str(&text).unwrap();
        let e = &back.extrinsics[0];
        for k in 0..3 {
            assert!((e.translation[k] - r.translation_m[k]).abs() < 1e-9);
        }
        for k in 0..4 {
            assert!((e.rotation_xyzw[k] - r.rotation_xyzw[k]).abs() < 1e-9);
        }
        assert!((e.time_offset_s - r.time_offset_s).abs() < 1e-12);
        assert_eq!(e.covariance_ros.len(), 36);
        assert_eq!((e.clock_rate_ppm, e.clock_reference_time_s), (None, None));
        assert!(!text.contains("clock_rate_ppm"));
    }

    /// An estimated clock rate reaches the robot files with the time its offset holds at; a
    /// rate only tested (one constant offset) does not.
    #[test]
    fn an_estimated_clock_rate_reaches_the_robot_files() {
        let mut r = result();
        let rate = lidarcal_core::result::ClockRateJson {
            rate_ppm: 212.5,
            rate_std_ppm: 20.0,
            measured_ppm: 212.5,
            reference_time_s: 1234.5,
            estimated: true,
            window_scatter: Some(1.0),
        };
        r.clock_rate = Some(rate.clone());
        let e = ExtrinsicYaml::of(&r);
        assert_eq!(
            (e.clock_rate_ppm, e.clock_reference_time_s),
            (Some(212.5), Some(1234.5))
        );
        assert!(urdf_joint(&r).contains("at 1234.5 s, moving by +212.5 ppm"));
        r.clock_rate = Some(lidarcal_core::result::ClockRateJson {
            estimated: false,
            rate_ppm: 0.0,
            ..rate
        });
        assert_eq!(ExtrinsicYaml::of(&r).clock_rate_ppm, None);
        assert!(!urdf_joint(&r).contains("ppm"));
    }

    /// An estimated clock jump reaches the robot files with its time (the offset holds after
    /// it); a jump only tested does not.
    #[test]
    fn an_estimated_clock_jump_reaches_the_robot_files() {
        let mut r = result();
        let jump = lidarcal_core::result::ClockJumpJson {
            size_ms: 20.25,
            size_std_ms: 0.5,
            measured_ms: 20.0,
            at_s: 1055.5,
            at_range_s: [1055.0, 1056.0],
            estimated: true,
            shown: true,
        };
        r.clock_jump = Some(jump.clone());
        let e = ExtrinsicYaml::of(&r);
        assert_eq!(
            (e.clock_jump_ms, e.clock_jump_at_s),
            (Some(20.25), Some(1055.5))
        );
        let text = serde_norway::to_string(&e).unwrap();
        assert!(text.contains("clock_jump_ms"), "{text}");
        assert!(urdf_joint(&r).contains("after its clock jumped +20.25 ms at 1055.5 s"));
        r.clock_jump = Some(lidarcal_core::result::ClockJumpJson {
            estimated: false,
            size_ms: 0.0,
            ..jump
        });
        assert_eq!(ExtrinsicYaml::of(&r).clock_jump_ms, None);
        assert!(!urdf_joint(&r).contains("jumped"));
    }
}
