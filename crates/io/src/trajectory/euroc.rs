//! EuRoC ground truth: `t_ns, px, py, pz, qw, qx, qy, qz, ...` (further columns ignored).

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
        expect_fields(path, l, 8, true, "timestamp_ns, px, py, pz, qw, qx, qy, qz")?;
        let f = &l.fields;
        if f[..8].iter().any(|v| !v.is_finite())
            || !is_plausible(f[0] * 1e-9)
            || f[1..4].iter().any(|v| !is_plausible(*v))
        {
            report.non_finite_lines.push(l.line);
            continue;
        }
        let pose = pose_from_quaternion(
            path,
            l.line,
            [f[1], f[2], f[3]],
            [f[4], f[5], f[6], f[7]],
            report,
        )?;
        out.push(RawPose {
            t_s: f[0] * 1e-9,
            pose,
        });
    }
    Ok(out)
}
