//! The merged map of the whole run, every lidar placed by the run's result: an occupancy
//! octree (`map.bt`, OctoMap's format) and the points coloured by lidar (`map.ply`).

use super::run::{RunKind, RunRecord};
use super::scans::{clock_of, open};
use crate::error::PipelineError;
use crate::progress::Progress;
use lidarcal_core::{Pose, Trajectory, Vec3};
use lidarcal_evaluate::{EvaluateParams, Window};
use lidarcal_octree::{OccupancyParams, Octree};
use lidarcal_refine::Scans;

/// The merged map: the octree and each lidar's thinned points in the map's frame.
pub(crate) struct MergedMap {
    pub(crate) octree: Octree,
    pub(crate) points: Vec<Vec<Vec3>>,
    /// Scans inserted, by lidar.
    pub(crate) scans: Vec<usize>,
}

/// The map of `run` with every lidar at `placements` (`reference_from_lidar`); with `rays`
/// false, its points only (the octree left empty: pictures need no rays).
pub(crate) fn merged_map(
    run: &RunRecord,
    (reference, windows): (&Trajectory, &[Window]),
    placements: &[Pose],
    (params, rays): (&EvaluateParams, bool),
    progress: &mut dyn Progress,
) -> Result<MergedMap, PipelineError> {
    let occupancy = OccupancyParams {
        resolution_m: params.map_resolution_m,
        ..params.free_space.clone()
    };
    let mut map = MergedMap {
        octree: Octree::new(&occupancy),
        points: vec![Vec::new(); run.lidars.len()],
        scans: vec![0; run.lidars.len()],
    };
    let thin = params.map_resolution_m;
    // Without rays (pictures only) the points alone are gathered: the octree stays empty.
    let trace = rays;
    let insert = |map: &mut MergedMap, j: usize, world_from_sensor: Pose, points: &[Vec3]| {
        let world: Vec<Vec3> = points
            .iter()
            .map(|p| (world_from_sensor * nalgebra::Point3::from(*p)).coords)
            .collect();
        let rays: Vec<[f64; 3]> = lidarcal_registration::voxel::voxel_downsample(&world, thin)
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect();
        if trace {
            let o = world_from_sensor.translation.vector;
            map.octree
                .insert_scan([o.x, o.y, o.z], &rays, Some(params.max_range_m));
        }
        map.points[j].extend(lidarcal_registration::voxel::voxel_downsample(
            &world,
            params.map_resolution_m,
        ));
        map.scans[j] += 1;
    };
    if run.kind == RunKind::Snapshot {
        // One scene: the scenes are different places.
        if let Some(w) = windows.first() {
            for (j, scans) in w.scans.iter().enumerate() {
                for s in scans {
                    insert(&mut map, j, placements[j], &s.points);
                }
            }
        }
        return Ok(map);
    }
    let odometry = lidarcal_odometry::OdometryParams {
        scan_voxel_m: thin,
        ..run.config.odometry.clone()
    };
    let settled = run.settled_from().map(|s| s.2);
    progress.start("the merged map", run.lidars.len());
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
        let scans = Scans {
            source: source.as_ref(),
            trajectory,
        };
        let by_reference = (j > 0).then(|| (reference, &placements[j], clock));
        let span = super::scans::deskew_span(params);
        for k in picks(source.as_ref(), params) {
            let got = lidarcal_refine::deskewed_scan(&scans, k, &odometry, by_reference, span)
                .map_err(|e| PipelineError::Input(format!("lidar '{}': {e}", lidar.name)))?;
            let Some((points, t_s)) = got else { continue };
            if settled.is_some_and(|from| clock.reference_time(t_s) < from) {
                continue; // before a mount's change: the result does not hold there
            }
            let Some(world_from_reference) = reference.pose_at(clock.reference_time(t_s)) else {
                continue;
            };
            insert(&mut map, j, world_from_reference * placements[j], &points);
        }
        progress.advance(j + 1, run.lidars.len());
    }
    Ok(map)
}

/// The scans of one lidar that go into the map: one per `map_interval_s`, at most
/// `map_max_scans`, spread over the recording.
fn picks(source: &dyn lidarcal_odometry::ScanSource, params: &EvaluateParams) -> Vec<usize> {
    let n = source.len();
    if n == 0 {
        return Vec::new();
    }
    let span = source.stamp_s(n - 1) - source.stamp_s(0);
    let wanted =
        ((span / params.map_interval_s).floor() as usize + 1).clamp(1, params.map_max_scans.min(n));
    if wanted == 1 {
        return vec![n / 2];
    }
    let mut v: Vec<usize> = (0..wanted).map(|i| i * (n - 1) / (wanted - 1)).collect();
    v.dedup();
    v
}

/// `map.ply`: binary little-endian, x y z (float) and the lidar's colour (uchar).
pub(crate) fn ply(map: &MergedMap) -> Vec<u8> {
    let n: usize = map.points.iter().map(Vec::len).sum();
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment lidarcal evaluate: every lidar's points placed by the run's result, coloured by lidar\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    .into_bytes();
    for (j, pts) in map.points.iter().enumerate() {
        // The report's colours, so that the PLY and the pictures agree.
        let c = lidarcal_report::colour(j);
        for p in pts {
            for v in [p.x, p.y, p.z] {
                out.extend_from_slice(&(v as f32).to_le_bytes());
            }
            out.extend_from_slice(&c);
        }
    }
    out
}
