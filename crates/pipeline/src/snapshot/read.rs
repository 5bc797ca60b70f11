//! Reading a scene's scans: files, or a recording's topics (the reference's middle message,
//! the others' nearest), and the check that a recorded rig stood still.

use super::{SnapshotScan, SnapshotScene};
use crate::diagnostics::Kind;
use crate::error::PipelineError;
use crate::recording::{BagScans, StampSource};
use crate::{Config, Diagnostics};
use lidarcal_core::{PointCloud, Pose};
use lidarcal_odometry::ScanSource;

/// A recorded scan whose stamp lies farther than this from the reference's is named [s]
/// (a parked rig's scans may be apart; a rig that moved between them is not parked).
pub const MAX_STAMP_GAP_S: f64 = 0.5;

/// Every lidar's scan of `scene`, its fixes counted in `diagnostics`; an empty scan is an
/// error. A recorded reference gives its middle message; another recorded lidar the message
/// nearest to the reference's stamp.
pub(crate) fn read_scene(
    scene: &SnapshotScene,
    names: &[String],
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<Vec<PointCloud>, PipelineError> {
    let mut clouds = Vec::new();
    let mut reference_stamp: Option<f64> = None;
    for (k, scan) in scene.scans.iter().enumerate() {
        let (cloud, dropped, origin) = match scan {
            SnapshotScan::File(path) => {
                let (cloud, report) = lidarcal_io::pointcloud::read_scan(path)?;
                (cloud, report.non_finite_dropped, path.display().to_string())
            }
            SnapshotScan::Topic {
                path,
                topic,
                stamps,
            } => {
                let (cloud, dropped, origin, stamp) =
                    recorded_scan(path, topic, *stamps, reference_stamp, diagnostics)?;
                if k == 0 {
                    check_parked(path, topic, *stamps, stamp, &cloud, config, diagnostics);
                }
                match reference_stamp {
                    None if k == 0 => reference_stamp = Some(stamp),
                    Some(t) if (stamp - t).abs() > MAX_STAMP_GAP_S => {
                        let kind = Kind::SnapshotStampGap {
                            origin: origin.clone(),
                            lidar: names[k].clone(),
                            reference: names[0].clone(),
                            gap_s: (stamp - t).abs(),
                        };
                        diagnostics.push(1, kind);
                    }
                    _ => {}
                }
                (cloud, dropped, origin)
            }
        };
        if dropped > 0 {
            let origin = Some(origin.clone());
            diagnostics.push(dropped, Kind::NonFinitePoints { origin });
        }
        if cloud.points.is_empty() {
            return Err(PipelineError::Input(format!(
                "{origin}: the scan holds no finite point"
            )));
        }
        clouds.push(cloud);
    }
    Ok(clouds)
}

/// A rig that moves during the recording is not parked: the reference's next scan after the
/// one taken (the one before, at the end) is registered into it, and a motion above [`PARKED_M`] / [`PARKED_DEG`] is
/// named (the other lidars' scans were taken at other instants).
fn check_parked(
    path: &std::path::Path,
    topic: &str,
    stamps: StampSource,
    stamp: f64,
    cloud: &PointCloud,
    config: &Config,
    diagnostics: &mut Diagnostics,
) {
    let Ok(source) = BagScans::open(path, topic, stamps) else {
        return;
    };
    // The next scan, or the one before the last.
    let Some(next) = (0..source.len())
        .find(|&i| source.stamp_s(i) > stamp)
        .or_else(|| (0..source.len()).rev().find(|&i| source.stamp_s(i) < stamp))
    else {
        return;
    };
    let Ok(read) = source.read(next) else {
        return;
    };
    let Some(m) = lidarcal_refine::register_snapshot(
        cloud,
        &read.cloud,
        &Pose::identity(),
        &config.odometry,
        &config.refine,
    ) else {
        return;
    };
    let (t, r) = (
        m.a_from_b.translation.vector.norm(),
        m.a_from_b.rotation.angle().to_degrees(),
    );
    if t > PARKED_M || r > PARKED_DEG {
        let kind = Kind::RigMoved {
            source: format!("{}:{topic}", path.display()),
            cm: 100.0 * t,
            deg: r,
            seconds: (source.stamp_s(next) - stamp).abs(),
        };
        diagnostics.push(1, kind);
    }
}

/// A reference lidar that moved more than this between two scans is not parked [m].
pub const PARKED_M: f64 = 0.01;
/// See [`PARKED_M`] [deg].
pub const PARKED_DEG: f64 = 0.1;

/// The scan of `topic` nearest to `near` (its middle one without): the cloud, its dropped
/// points, its name in messages and its stamp.
fn recorded_scan(
    path: &std::path::Path,
    topic: &str,
    stamps: StampSource,
    near: Option<f64>,
    diagnostics: &mut Diagnostics,
) -> Result<(PointCloud, usize, String, f64), PipelineError> {
    let source = BagScans::open(path, topic, stamps)?;
    diagnostics.append(source.diagnostics.clone());
    if source.is_empty() {
        return Err(PipelineError::Input(format!(
            "{}:{topic}: no point-cloud message to take a scan from",
            path.display()
        )));
    }
    let pick = match near {
        None => source.len() / 2,
        Some(t) => (0..source.len())
            .min_by(|a, b| {
                (source.stamp_s(*a) - t)
                    .abs()
                    .total_cmp(&(source.stamp_s(*b) - t).abs())
            })
            .unwrap_or(0),
    };
    let stamp = source.stamp_s(pick);
    let origin = format!(
        "{}:{topic} (message {} of {}, at {stamp:.3} s)",
        path.display(),
        pick + 1,
        source.len()
    );
    let read = source
        .read(pick)
        .map_err(|e| PipelineError::Input(format!("{origin}: {e}")))?;
    Ok((read.cloud, read.non_finite_dropped, origin, stamp))
}
