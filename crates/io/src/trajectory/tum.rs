//! TUM (`t tx ty tz qx qy qz qw`) and the ETHZ CSV, which has the same fields.

use super::{expect_fields, pose_from_quaternion, RawPose, TrajectoryReport};
use crate::lines::DataLine;
use crate::IoError;
use lidarcal_core::trajectory::is_plausible;
use std::path::Path;

pub(crate) fn parse(
    path: &Path,
    lines: &[DataLine],
    report: &mut TrajectoryReport,
) -> Result<Vec<RawPose>, IoError> {
    let mut out = Vec::with_capacity(lines.len());
    for l in lines {
        expect_fields(path, l, 8, false, "timestamp tx ty tz qx qy qz qw")?;
        let f = &l.fields;
        if f.iter().any(|v| !is_plausible(*v)) {
            report.non_finite_lines.push(l.line);
            continue;
        }
        let pose = pose_from_quaternion(
            path,
            l.line,
            [f[1], f[2], f[3]],
            [f[7], f[4], f[5], f[6]],
            report,
        )?;
        out.push(RawPose { t_s: f[0], pose });
    }
    Ok(out)
}
