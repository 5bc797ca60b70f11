//! KITTI poses: 12 numbers a line, the 3x4 row-major `world_from_sensor` matrix; times from a
//! separate file (one time in seconds a line), else 10 Hz from zero (reported).

use super::{expect_fields, RawPose, TrajectoryReport};
use crate::lines::{data_lines, invalid, parse_error, read_text, DataLine};
use crate::IoError;
use lidarcal_core::trajectory::{is_plausible, MAX_MAGNITUDE};
use lidarcal_core::{Mat3, Pose};
use nalgebra::{Rotation3, Translation3, UnitQuaternion};
use std::path::Path;

/// Largest accepted `|R^T R - I|` of a pose matrix.
const ORTHONORMAL_TOL: f64 = 1e-3;

pub(crate) fn read_times(path: &Path) -> Result<Vec<f64>, IoError> {
    let text = read_text(path)?;
    let lines = data_lines(path, &text)?;
    lines
        .iter()
        .map(|l| match l.fields.as_slice() {
            [t] if is_plausible(*t) => Ok(*t),
            _ => Err(parse_error(
                path,
                l.line,
                format!("expected one finite time in seconds, within {MAX_MAGNITUDE:e} s"),
            )),
        })
        .collect()
}

pub(crate) fn parse(
    path: &Path,
    lines: &[DataLine],
    times: Option<(&Path, &[f64])>,
    report: &mut TrajectoryReport,
) -> Result<Vec<RawPose>, IoError> {
    let times = match times {
        Some((t, v)) => {
            if v.len() != lines.len() {
                return Err(invalid(
                    t,
                    format!(
                        "{} times for {} poses in {}: expected one time per pose",
                        v.len(),
                        lines.len(),
                        path.display()
                    ),
                ));
            }
            v.to_vec()
        }
        None => {
            report.synthetic_times = true;
            (0..lines.len()).map(|k| k as f64 * 0.1).collect()
        }
    };
    let mut out = Vec::with_capacity(lines.len());
    for (l, t) in lines.iter().zip(times) {
        expect_fields(path, l, 12, false, "a 3x4 row-major pose matrix")?;
        let f = &l.fields;
        if f.iter().any(|v| !is_plausible(*v)) || !is_plausible(t) {
            report.non_finite_lines.push(l.line);
            continue;
        }
        let m = Mat3::new(f[0], f[1], f[2], f[4], f[5], f[6], f[8], f[9], f[10]);
        let dev = (m.transpose() * m - Mat3::identity()).norm();
        if dev > ORTHONORMAL_TOL {
            return Err(parse_error(path, l.line, format!("rotation block is not orthonormal (|R^T R - I| = {dev:.2e}): expected a rigid transform")));
        }
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m));
        out.push(RawPose {
            t_s: t,
            pose: Pose::from_parts(Translation3::new(f[3], f[7], f[11]), q),
        });
    }
    Ok(out)
}
