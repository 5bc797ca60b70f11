//! Per-lidar odometry of a scan source: the odometry crate's [`run_sequence`], its frames as a
//! trajectory with motion covariances, and what it skipped as warnings.

use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use crate::progress::Progress;
use crate::source::FolderSource;
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::Trajectory;
use lidarcal_io::covariance::StampedCovariance;
use lidarcal_odometry::{run_sequence, scene, OdometryParams, OdometryRun, ScanSource, Scene};
use std::path::Path;

/// What the odometry produced.
#[derive(Clone, Debug)]
pub struct OdometryOutput {
    /// `world_from_sensor` per registered scan.
    pub trajectory: Trajectory,
    /// Motion covariance per pose except the first.
    pub covariances: Vec<StampedCovariance>,
    /// Counts of what was skipped or doubted.
    pub diagnostics: Diagnostics,
    /// The parameters the odometry ran with (fitted to the scene, see [`fit_to_scene`]).
    pub params: OdometryParams,
    /// What the scans said of the scene (`None`: not fitted).
    pub scene: Option<Scene>,
}

impl OdometryOutput {
    /// Length of the path travelled [m].
    pub fn path_length_m(&self) -> f64 {
        self.trajectory
            .poses
            .windows(2)
            .map(|w| {
                (w[1].world_from_sensor.translation.vector
                    - w[0].world_from_sensor.translation.vector)
                    .norm()
            })
            .sum()
    }
}

/// Odometry over the scan folder `dir` (see [`odometry_of`]).
pub fn odometry_of_folder(
    dir: &Path,
    rate_hz: Option<f64>,
    params: &OdometryParams,
    progress: &mut dyn Progress,
) -> Result<OdometryOutput, PipelineError> {
    params.validate()?;
    let source = FolderSource::open(dir, rate_hz)?;
    odometry_of(&source, &dir.display().to_string(), params, progress)
}

/// Odometry over a topic of point clouds in a recording (see [`crate::recording::BagScans`]);
/// what opening the topic found comes first in the warnings.
pub fn odometry_of_recording(
    path: &Path,
    topic: &str,
    stamps: crate::recording::StampSource,
    params: &OdometryParams,
    progress: &mut dyn Progress,
) -> Result<OdometryOutput, PipelineError> {
    params.validate()?;
    let source = crate::recording::BagScans::open(path, topic, stamps)?;
    let mut out = odometry_of(
        &source,
        &format!("{}:{topic}", path.display()),
        params,
        progress,
    )?;
    let mut all = source.diagnostics.clone();
    all.warnings.append(&mut out.diagnostics.warnings);
    out.diagnostics = all;
    Ok(out)
}

/// Odometry over `source` (named `origin` in messages): one pass, or, when scans carry
/// per-point times and `params.deskew_passes` is 2, a second pass deskewed with the first
/// pass's velocities.
pub fn odometry_of(
    source: &dyn ScanSource,
    origin: &str,
    params: &OdometryParams,
    progress: &mut dyn Progress,
) -> Result<OdometryOutput, PipelineError> {
    params.validate()?;
    let (fitted, scene) = fit_to_scene(source, params);
    fitted.validate()?;
    let stage = format!("odometry of {origin}");
    progress.start(&stage, source.len());
    let start = std::time::Instant::now();
    let run = run_sequence(source, &fitted, &mut |done, total| {
        progress.advance(done, total)
    })?;
    progress.finish(&stage, start.elapsed().as_secs_f64());
    let mut out = output(source, origin, run, fitted)?;
    out.scene = scene;
    Ok(out)
}

/// `params` fitted to the scene of a few scans spread through `source`
/// ([`lidarcal_odometry::scene`]); as given when `fit_to_scene` is off or no sampled scan
/// could be read (the odometry then reports the unreadable ones itself). A few reads of
/// thousands: the cost of reading the sampled scans twice is nothing (a recording is
/// sampled within its first scans, so that its stream restarts from near its start).
pub fn fit_to_scene(
    source: &dyn ScanSource,
    params: &OdometryParams,
) -> (OdometryParams, Option<Scene>) {
    if !params.fit_to_scene {
        return (params.clone(), None);
    }
    let picks = scene::sampled_scans(source);
    let read = |k: &usize| source.read(*k).ok().map(|r| r.cloud);
    // Files side by side (the reads are most of the fit's cost: 9 HDL-64E scans, 30 ms);
    // a stream in order.
    let clouds: Vec<_> = if source.reads_any_scan_cheaply() {
        use rayon::prelude::*;
        picks.par_iter().filter_map(read).collect()
    } else {
        picks.iter().filter_map(read).collect()
    };
    match Scene::of(&clouds) {
        Some(s) => (params.fitted(&s), Some(s)),
        None => (params.clone(), None),
    }
}

/// A line for the user on what the fit chose.
pub fn describe_fit(out: &OdometryOutput) -> Option<String> {
    let s = out.scene?;
    let p = &out.params;
    let body = if s.body_fraction >= 0.01 {
        format!(
            " ({:.0}% of the returns, fixed in the lidar's frame, taken for the robot itself and left out)",
            100.0 * s.body_fraction
        )
    } else {
        String::new()
    };
    Some(if s.is_open() {
        format!(
            "scene: median range {:.2} m over {} scans{body}, an open scene: voxels {} / {} m (the defaults)",
            s.median_range_m, s.scans, p.map_voxel_m, p.scan_voxel_m
        )
    } else {
        format!(
            "scene: median range {:.2} m over {} scans{body}, narrower than {} m: voxels {:.2} / {:.2} m, near-range cut {:.2} m, rotation floor {:.3} deg, inflation {:.2} (odometry.fit_to_scene; a config's keys win)",
            s.median_range_m,
            s.scans,
            scene::OPEN_SCENE_RANGE_M,
            p.map_voxel_m,
            p.scan_voxel_m,
            p.min_range_m,
            p.covariance_floor_deg,
            p.covariance_inflation
        )
    })
}

/// The trajectory, covariances and warnings of a finished run.
fn output(
    source: &dyn ScanSource,
    origin: &str,
    run: OdometryRun,
    params: OdometryParams,
) -> Result<OdometryOutput, PipelineError> {
    let mut diagnostics = Diagnostics::default();
    let kept_out = run.kept_out_of_map();
    if kept_out > 0 {
        diagnostics.warn(kept_out, format!("{kept_out} scans matched the map ambiguously (rival matches or an unfinished iteration beyond doubtful_match_deg): kept out of the map; their motions carry that uncertainty in the covariance file"));
    }
    let held = run.held_to_prediction();
    if held > 0 {
        diagnostics.warn(held, format!("{held} scans matched the map weakly along some direction (a corridor along its axis, a floor seen alone): there the motion was held to the constant-velocity prediction, and its covariance says how uncertain that is (odometry.prediction_sigma_m, prediction_sigma_deg)"));
    }
    if run.unrelated_times > 0 {
        let n = run.unrelated_times;
        diagnostics.warn(n, format!("{n} scans carry per-point times neither relative to the scan (under {} s) nor within {} s of its stamp: those poses are stamped at the scan's stamp, not at their sweep's middle", lidarcal_odometry::sequence::RELATIVE_TIME_LIMIT_S, lidarcal_odometry::sequence::ABSOLUTE_TIME_AGREEMENT_S));
    }
    if let Some(first) = &run.first_unreadable {
        let n = run.unreadable.len();
        diagnostics.warn(
            n,
            format!("{n} scans could not be read and were skipped (first: {first})"),
        );
    }
    if run.non_finite_points > 0 {
        let n = run.non_finite_points;
        diagnostics.warn(n, format!("{n} NaN/inf points dropped"));
    }
    if let Some(&first) = run.too_few_points.first() {
        let n = run.too_few_points.len();
        diagnostics.warn(
            n,
            format!(
                "{n} scans skipped for too few usable points (first: {})",
                source.name(first)
            ),
        );
    }
    if let Some(&first) = run.lost_track.first() {
        let n = run.lost_track.len();
        diagnostics.warn(
            n,
            format!(
                "{n} scans skipped: no overlap with the map (first: {})",
                source.name(first)
            ),
        );
    }
    if run.frames.len() < 2 {
        return Err(PipelineError::Input(format!(
            "{origin}: fewer than 2 scans could be registered; nothing to write"
        )));
    }
    let mut poses = Vec::with_capacity(run.frames.len());
    let mut covariances = Vec::with_capacity(run.frames.len());
    for f in &run.frames {
        if !poses.is_empty() {
            covariances.push(StampedCovariance {
                t_s: f.t_s,
                covariance: f.covariance,
            });
        }
        poses.push(StampedPose {
            t_s: f.t_s,
            world_from_sensor: f.world_from_sensor,
        });
    }
    Ok(OdometryOutput {
        trajectory: Trajectory { poses },
        covariances,
        diagnostics,
        params,
        scene: None,
    })
}
