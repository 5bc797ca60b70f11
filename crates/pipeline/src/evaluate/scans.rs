//! The windows of a run: every lidar's scans about instants spread over the recording,
//! each deskewed with its own trajectory and stamped on the reference's clock by the run's
//! clock model; a snapshot's scenes, one window each.

use super::run::{RunKind, RunRecord};
use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use crate::progress::Progress;
use crate::rig::LidarSource;
use lidarcal_core::{Pose, StampedPose, Trajectory};
use lidarcal_evaluate::{EvaluateParams, LidarScan, Window};
use lidarcal_odometry::ScanSource;
use lidarcal_refine::{Clock, ClockJump, Scans};
use rayon::prelude::*;

/// A lidar's clock against the reference's, as its result states it (the reference: none).
pub(crate) fn clock_of(r: Option<&lidarcal_core::CalibrationResult>) -> Clock {
    let Some(r) = r else {
        return Clock::constant(0.0);
    };
    let mut clock = Clock::constant(r.time_offset_s);
    if let Some(rate) = r.clock_rate.as_ref().filter(|c| c.estimated) {
        clock.rate = rate.rate_ppm * 1e-6;
        clock.reference_s = rate.reference_time_s;
    }
    clock.jump = r
        .clock_jump
        .as_ref()
        .filter(|j| j.estimated)
        .map(|j| ClockJump {
            at_s: j.at_s,
            size_s: j.size_ms * 1e-3,
            variance_s2: 0.0,
        });
    clock
}

/// A lidar's scans as a source the stages read.
pub(crate) fn open(source: &LidarSource) -> Result<Box<dyn ScanSource>, PipelineError> {
    match source {
        LidarSource::Scans(dir) => Ok(Box::new(crate::source::FolderSource::open(dir, None)?)),
        LidarSource::Recording {
            path,
            topic,
            stamps,
        } => Ok(Box::new(crate::recording::BagScans::open(
            path, topic, *stamps,
        )?)),
        LidarSource::Trajectory(_) => Err(PipelineError::Input(
            "evaluate needs every lidar's scans; a trajectory file has none".into(),
        )),
    }
}

/// A trajectory that stays at the origin (a parked rig's reference).
/// The poses that give the velocity deskewing a scan (`evaluate.deskew_span_s`).
pub(crate) fn deskew_span(params: &EvaluateParams) -> lidarcal_refine::VelocitySpan {
    lidarcal_refine::VelocitySpan::of(params.deskew_span_s)
}

fn parked() -> Trajectory {
    let p = |t_s| StampedPose {
        t_s,
        world_from_sensor: Pose::identity(),
    };
    Trajectory {
        poses: vec![p(-1.0), p(1.0)],
    }
}

/// The windows' instants: at most `params.windows`, evenly over the reference's span (each
/// whole window inside it).
fn centres(reference: &Trajectory, params: &EvaluateParams, from_s: Option<f64>) -> Vec<f64> {
    let Some((t0, t1)) = reference.span_s() else {
        return Vec::new();
    };
    let t0 = from_s.map_or(t0, |f| t0.max(f));
    let half = 0.5 * params.window_s;
    let (lo, hi) = (t0 + half, t1 - half);
    if hi < lo {
        return Vec::new();
    }
    let n = (((t1 - t0) / params.window_s).floor() as usize).clamp(1, params.windows);
    (0..n)
        .map(|i| lo + (hi - lo) * (i as f64 + 0.5) / n as f64)
        .collect()
}

/// The run's windows and the reference's trajectory that places them.
pub(crate) fn windows(
    run: &RunRecord,
    (params, finals): (&EvaluateParams, &[Pose]),
    diagnostics: &mut Diagnostics,
    progress: &mut dyn Progress,
) -> Result<(Trajectory, Vec<Window>), PipelineError> {
    match run.kind {
        RunKind::Snapshot => snapshot_windows(run, finals, diagnostics),
        RunKind::Calibrate => recording_windows(run, params, progress),
    }
}

/// A parked scene is cut into this many sectors about the reference (by each point's bearing
/// where the run's result places it), each a window: a snapshot of one or three scenes has
/// too few windows for a bootstrap otherwise, and a scene's sectors see different surfaces.
/// The sectors hold equal shares of the other lidars' points, so that a narrow lidar (a
/// Livox's 38 degrees) is cut as finely as a spinning one.
const SECTORS: usize = 8;

/// The bearings [rad] about the reference parting a scene's sectors: the quantiles of the
/// non-reference lidars' points' bearings.
fn sector_bounds(clouds: &[lidarcal_core::PointCloud], finals: &[Pose]) -> Vec<f64> {
    let mut bearings: Vec<f64> = clouds
        .iter()
        .zip(finals)
        .skip(1)
        .flat_map(|(c, x)| {
            let step = (c.points.len() / 20_000).max(1);
            c.points.iter().step_by(step).map(move |p| {
                let q = x * nalgebra::Point3::from(*p);
                q.y.atan2(q.x)
            })
        })
        .collect();
    bearings.sort_by(f64::total_cmp);
    if bearings.is_empty() {
        return Vec::new();
    }
    (1..SECTORS)
        .map(|k| bearings[k * bearings.len() / SECTORS])
        .collect()
}

fn snapshot_windows(
    run: &RunRecord,
    finals: &[Pose],
    diagnostics: &mut Diagnostics,
) -> Result<(Trajectory, Vec<Window>), PipelineError> {
    let reference = parked();
    let names = run.names();
    let mut out = Vec::new();
    for (label, scans) in &run.scenes {
        let scene = crate::snapshot::SnapshotScene {
            label: label.clone(),
            scans: scans.clone(),
        };
        let clouds = crate::snapshot::read_scene(&scene, &names, &run.config, diagnostics)?;
        let bounds = sector_bounds(&clouds, finals);
        let mut sectors: Vec<Vec<Vec<LidarScan>>> = vec![Vec::new(); SECTORS];
        for (j, c) in clouds.into_iter().enumerate() {
            let mut parts: Vec<Vec<lidarcal_core::Vec3>> = vec![Vec::new(); SECTORS];
            for p in c.points {
                let q = finals[j] * nalgebra::Point3::from(p);
                let bearing = q.y.atan2(q.x);
                parts[bounds.partition_point(|b| *b < bearing)].push(p);
            }
            for (k, points) in parts.into_iter().enumerate() {
                sectors[k].push(vec![LidarScan {
                    reference_time_s: 0.0,
                    points,
                }]);
            }
        }
        out.extend(
            sectors
                .into_iter()
                .filter_map(|scans| Window::new(&reference, 0.0, scans)),
        );
    }
    Ok((reference, out))
}

fn recording_windows(
    run: &RunRecord,
    params: &EvaluateParams,
    progress: &mut dyn Progress,
) -> Result<(Trajectory, Vec<Window>), PipelineError> {
    let reference = run.lidars[0].trajectory.clone().unwrap_or_default();
    let centres = centres(&reference, params, run.settled_from().map(|s| s.2));
    if centres.len() < 3 {
        return Err(PipelineError::Input(format!(
            "{}: the reference's trajectory spans too little of the recording for three windows of {} s",
            run.dir.display(),
            params.window_s
        )));
    }
    // The lidars' scans at the finest thinning any metric asks for.
    let odometry = lidarcal_odometry::OdometryParams {
        scan_voxel_m: params.ray_voxel_m,
        ..run.config.odometry.clone()
    };
    let half = 0.5 * params.window_s;
    let mut by_lidar: Vec<Vec<Vec<LidarScan>>> = Vec::new();
    progress.start("reading the windows' scans", run.lidars.len());
    for (j, lidar) in run.lidars.iter().enumerate() {
        let source = open(
            lidar
                .source
                .as_ref()
                .expect("a recording's lidars have scans"),
        )?;
        let trajectory = lidar
            .trajectory
            .as_ref()
            .expect("a recording's lidars have trajectories");
        let clock = clock_of(lidar.result.as_ref());
        let picks: Vec<(usize, usize)> = (0..source.len())
            .filter_map(|k| {
                let t = clock.reference_time(source.stamp_s(k));
                centres
                    .iter()
                    .position(|c| (t - c).abs() <= half)
                    .map(|w| (k, w))
            })
            .collect();
        let scans = Scans {
            source: source.as_ref(),
            trajectory,
        };
        // Every lidar but the reference deskewed with the reference's motion through the
        // run's extrinsic, the trajectory that places it (each candidate alike).
        let placed_by = (j > 0)
            .then(|| lidar.result.as_ref().and_then(|r| r.parent_from_child()))
            .flatten();
        let by_reference = placed_by.as_ref().map(|x| (&reference, x, clock));
        let span = deskew_span(params);
        let read = |&(k, w): &(usize, usize)| -> Result<Option<(usize, LidarScan)>, PipelineError> {
            let got = lidarcal_refine::deskewed_scan(&scans, k, &odometry, by_reference, span)
                .map_err(|e| PipelineError::Input(format!("lidar '{}': {e}", lidar.name)))?;
            Ok(got.map(|(points, t_s)| {
                (
                    w,
                    LidarScan {
                        reference_time_s: clock.reference_time(t_s),
                        points,
                    },
                )
            }))
        };
        let read: Vec<Option<(usize, LidarScan)>> = if source.reads_any_scan_cheaply() {
            picks.par_iter().map(read).collect::<Result<_, _>>()?
        } else {
            picks.iter().map(read).collect::<Result<_, _>>()?
        };
        let mut per_window: Vec<Vec<LidarScan>> = vec![Vec::new(); centres.len()];
        for (w, s) in read.into_iter().flatten() {
            per_window[w].push(s);
        }
        by_lidar.push(per_window);
        progress.advance(j + 1, run.lidars.len());
    }
    let windows = centres
        .iter()
        .enumerate()
        .filter_map(|(w, &c)| {
            let scans: Vec<Vec<LidarScan>> = by_lidar
                .iter_mut()
                .map(|l| std::mem::take(&mut l[w]))
                .collect();
            Window::new(&reference, c, scans)
        })
        .collect();
    Ok((reference, windows))
}
