//! Trajectory files: TUM, KITTI, EuRoC ground truth, and the CSV of ethz-asl hand-eye data.
//!
//! | format | one data line | time |
//! |---|---|---|
//! | TUM | `t tx ty tz qx qy qz qw` | seconds |
//! | KITTI | 12 numbers, the 3x4 row-major `world_from_sensor` | times file, else 10 Hz |
//! | EuRoC | `t_ns, px, py, pz, qw, qx, qy, qz, ...` | nanoseconds |
//! | ETHZ CSV | `t, x, y, z, qx, qy, qz, qw` | seconds |
//!
//! Fields may be separated by spaces, tabs or commas; `#` starts a comment. Unsorted files are
//! sorted (reported), repeated stamps keep their first pose (reported), lines with NaN or
//! infinite values are skipped (reported with their line numbers), quaternions are normalised
//! when within 1% of unit length and rejected otherwise.

mod euroc;
mod kitti;
mod tum;

use crate::lines::{data_lines, invalid, parse_error};
use crate::IoError;
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{Pose, Trajectory};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use std::path::Path;

/// A trajectory file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrajectoryFormat {
    /// `t tx ty tz qx qy qz qw` (what evo reads).
    Tum,
    /// 3x4 row-major pose matrices, one per line.
    Kitti,
    /// EuRoC ground-truth CSV (`t_ns, p, q_wxyz, ...`).
    Euroc,
    /// `t, x, y, z, qx, qy, qz, qw` CSV (ethz-asl/hand_eye_calibration); the same fields as TUM.
    EthzCsv,
}

impl TrajectoryFormat {
    /// Parse a `--format` name.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name.to_ascii_lowercase().as_str() {
            "tum" => Self::Tum,
            "kitti" => Self::Kitti,
            "euroc" => Self::Euroc,
            "csv" | "ethz" => Self::EthzCsv,
            _ => return None,
        })
    }

    /// Accepted `--format` names.
    pub const NAMES: [&'static str; 4] = ["tum", "kitti", "euroc", "csv"];

    /// Guess the format from the extension, then from the first data line.
    pub fn detect(path: &Path, text: &str) -> Result<Self, IoError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "tum" => return Ok(Self::Tum),
            "kitti" => return Ok(Self::Kitti),
            _ => {}
        }
        let first = data_lines(path, text)?.into_iter().next();
        let Some(first) = first else {
            return Err(invalid(
                path,
                "no data lines: the file is empty or only comments",
            ));
        };
        let n = first.fields.len();
        let euroc_header = text
            .lines()
            .next()
            .is_some_and(|l| l.contains("p_RS_R") || l.contains("q_RS_w"));
        Ok(match (n, ext.as_str()) {
            (12, _) => Self::Kitti,
            (8, "csv") if !euroc_header && first.fields[0] < 1e12 => Self::EthzCsv,
            (n, _) if n >= 8 && (euroc_header || first.fields[0] > 1e12) => Self::Euroc,
            (8, _) => Self::Tum,
            _ => {
                return Err(parse_error(
                    path,
                    first.line,
                    format!("{n} fields: expected 8 (TUM or CSV), 12 (KITTI) or at least 8 with a nanosecond stamp (EuRoC); name the format explicitly (tum, kitti, euroc or csv)"),
                ))
            }
        })
    }
}

/// What the reader fixed or skipped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrajectoryReport {
    /// The format read.
    pub format: Option<TrajectoryFormat>,
    /// Poses kept.
    pub poses: usize,
    /// The file was not in time order (it was sorted).
    pub was_unsorted: bool,
    /// How it was out of order.
    pub sort: lidarcal_core::trajectory::SortReport,
    /// Poses dropped because their stamp repeated an earlier one.
    pub duplicates_dropped: usize,
    /// Line numbers skipped for NaN, infinite or absurd values (a stamp or coordinate beyond
    /// [`lidarcal_core::trajectory::MAX_MAGNITUDE`]).
    pub non_finite_lines: Vec<usize>,
    /// Quaternions that were slightly off unit length and were normalised.
    pub normalised_quaternions: usize,
    /// KITTI without a times file: stamps were made at 10 Hz.
    pub synthetic_times: bool,
}

impl TrajectoryReport {
    /// One warning line per fix, for the user.
    pub fn warnings(&self, path: &Path) -> Vec<String> {
        let p = path.display();
        let mut w = Vec::new();
        if let Some(text) = self.sort.out_of_order() {
            w.push(format!("{p}: {text}"));
        }
        if self.duplicates_dropped > 0 {
            w.push(format!(
                "{p}: {} poses with a repeated stamp dropped (first kept)",
                self.duplicates_dropped
            ));
        }
        if !self.non_finite_lines.is_empty() {
            let shown: Vec<String> = self
                .non_finite_lines
                .iter()
                .take(5)
                .map(|l| l.to_string())
                .collect();
            w.push(format!(
                "{p}: {} lines with NaN, infinite or absurd values (beyond 1e12 s or m) skipped (lines {}{})",
                self.non_finite_lines.len(),
                shown.join(", "),
                if self.non_finite_lines.len() > 5 {
                    ", ..."
                } else {
                    ""
                }
            ));
        }
        if self.normalised_quaternions > 0 {
            w.push(format!(
                "{p}: {} quaternions normalised (within 1% of unit length)",
                self.normalised_quaternions
            ));
        }
        if self.synthetic_times {
            w.push(format!(
                "{p}: no times file for KITTI poses; assumed 10 Hz from t = 0 (give its times file)"
            ));
        }
        w
    }
}

/// A pose line before sorting.
pub(crate) struct RawPose {
    pub t_s: f64,
    pub pose: Pose,
}

/// Largest accepted deviation of a quaternion's norm from 1.
const QUATERNION_NORM_TOL: f64 = 0.01;

/// Build a pose from a translation and a quaternion (w, x, y, z), checking its norm.
pub(crate) fn pose_from_quaternion(
    path: &Path,
    line: usize,
    t: [f64; 3],
    q_wxyz: [f64; 4],
    report: &mut TrajectoryReport,
) -> Result<Pose, IoError> {
    let q = Quaternion::new(q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3]);
    let n = q.norm();
    if (n - 1.0).abs() > QUATERNION_NORM_TOL {
        return Err(parse_error(path, line, format!("quaternion norm {n:.6} is far from 1: expected a unit quaternion (check the field order)")));
    }
    if (n - 1.0).abs() > 1e-6 {
        report.normalised_quaternions += 1;
    }
    Ok(Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The other kinds of file a user may pass as a trajectory by mistake, told by their magic
/// bytes or extension: an error that says what the file is and where it goes instead.
fn not_a_trajectory(path: &Path, bytes: &[u8]) -> Option<IoError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let head = &bytes[..bytes.len().min(64)];
    let text_head = String::from_utf8_lossy(head);
    let scan = "a scan, not a trajectory: give a folder of scans to the odometry, which writes the trajectory and its motion covariances";
    let bag = "not a trajectory file: reading its pose or odometry topics is not supported yet; export them as TUM (`t x y z qx qy qz qw`)";
    let what = if text_head.starts_with("# .PCD")
        || text_head.starts_with("VERSION .")
        || ext.as_deref() == Some("pcd")
    {
        format!("this is a PCD point cloud, {scan}")
    } else if head.starts_with(b"ply\n")
        || head.starts_with(b"ply\r\n")
        || ext.as_deref() == Some("ply")
    {
        format!("this is a PLY point cloud, {scan}")
    } else if head.starts_with(b"#ROSBAG V2.0") || ext.as_deref() == Some("bag") {
        format!("this is a ROS1 bag, {bag}")
    } else if head.starts_with(b"\x89MCAP") || ext.as_deref() == Some("mcap") {
        format!("this is an MCAP (ROS2) bag, {bag}")
    } else if head.starts_with(b"SQLite format 3\0") || ext.as_deref() == Some("db3") {
        format!("this is a ROS2 bag (.db3), {bag}")
    } else if text_head.trim_start().starts_with('{') {
        "this is a JSON file (a result.json?), not a trajectory; a result.json is a prior"
            .to_string()
    } else if ext.as_deref() == Some("bin")
        && bytes.len().is_multiple_of(16)
        && !bytes.is_empty()
        && bytes.iter().take(256).any(|b| !b.is_ascii())
    {
        format!("this looks like a KITTI .bin point cloud, {scan}")
    } else {
        return None;
    };
    Some(crate::lines::invalid(path, what))
}

/// Read a trajectory. `format` overrides detection; `kitti_times` is the times file of a
/// KITTI pose file (one time in seconds per line).
pub fn read_trajectory(
    path: &Path,
    format: Option<TrajectoryFormat>,
    kitti_times: Option<&Path>,
) -> Result<(Trajectory, TrajectoryReport), IoError> {
    let bytes = std::fs::read(path).map_err(|source| IoError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    if let Some(e) = not_a_trajectory(path, &bytes) {
        return Err(e);
    }
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let times = kitti_times
        .map(|t| kitti::read_times(t).map(|v| (t, v)))
        .transpose()?;
    parse_trajectory(
        path,
        &text,
        format,
        times.as_ref().map(|(p, v)| (*p, v.as_slice())),
    )
}

/// Parse trajectory text; `path` only names the source in messages. `kitti_times` is the
/// times file's path and its values.
pub fn parse_trajectory(
    path: &Path,
    text: &str,
    format: Option<TrajectoryFormat>,
    kitti_times: Option<(&Path, &[f64])>,
) -> Result<(Trajectory, TrajectoryReport), IoError> {
    let format = match format {
        Some(f) => f,
        None => TrajectoryFormat::detect(path, text)?,
    };
    let mut report = TrajectoryReport {
        format: Some(format),
        ..Default::default()
    };
    let lines = data_lines(path, text)?;
    if lines.is_empty() {
        return Err(invalid(
            path,
            "no data lines: the file is empty or only comments",
        ));
    }
    let raw = match format {
        TrajectoryFormat::Tum | TrajectoryFormat::EthzCsv => tum::parse(path, &lines, &mut report)?,
        TrajectoryFormat::Euroc => euroc::parse(path, &lines, &mut report)?,
        TrajectoryFormat::Kitti => kitti::parse(path, &lines, kitti_times, &mut report)?,
    };
    if raw.is_empty() {
        return Err(invalid(
            path,
            "no usable poses: every line was skipped (see the warnings)",
        ));
    }
    let (traj, sort) = Trajectory::from_unsorted(
        raw.into_iter()
            .map(|r| StampedPose {
                t_s: r.t_s,
                world_from_sensor: r.pose,
            })
            .collect(),
    );
    report.was_unsorted = sort.was_unsorted;
    report.sort = sort;
    report.duplicates_dropped = sort.duplicates_dropped;
    report.poses = traj.len();
    Ok((traj, report))
}

/// Write a trajectory in TUM format (`t tx ty tz qx qy qz qw`, 9 decimals).
pub fn write_tum(path: &Path, traj: &Trajectory) -> Result<(), IoError> {
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for p in &traj.poses {
        let t = p.world_from_sensor.translation.vector;
        let q = p.world_from_sensor.rotation;
        s.push_str(&format!(
            "{:.9} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}\n",
            p.t_s, t.x, t.y, t.z, q.i, q.j, q.k, q.w
        ));
    }
    std::fs::write(path, s).map_err(|source| IoError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Check a line has exactly `n` fields (or at least `n` when `at_least`).
pub(crate) fn expect_fields(
    path: &Path,
    line: &crate::lines::DataLine,
    n: usize,
    at_least: bool,
    what: &str,
) -> Result<(), IoError> {
    let k = line.fields.len();
    if k == n || (at_least && k > n) {
        return Ok(());
    }
    Err(parse_error(
        path,
        line.line,
        format!(
            "{k} fields, expected {}{n}: {what}",
            if at_least { "at least " } else { "" }
        ),
    ))
}
