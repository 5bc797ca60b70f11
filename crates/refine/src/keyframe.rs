//! One keyframe: the other lidar's scan registered into the reference lidar's local map at
//! that instant, giving one direct measurement of the extrinsic.

use crate::params::RefineParams;
use crate::Clock;
use lidarcal_core::{se3, Mat6, Pose, Trajectory, Vec3, Vec6};
use lidarcal_odometry::gaussian_map::GaussianMap;
use lidarcal_odometry::sequence::sweep_stamp;
use lidarcal_odometry::vgicp::{clustered_covariance, register_to_map, VgicpParams};
use lidarcal_odometry::{Odometry, OdometryParams, PreparedScan, ScanSource};

/// A lidar's scans and the trajectory its odometry gave them (`world_from_sensor` stamped at
/// each sweep's middle, as [`lidarcal_odometry::run_sequence`] stamps it).
#[derive(Clone, Copy)]
pub struct Scans<'a> {
    /// The scans.
    pub source: &'a dyn ScanSource,
    /// Their trajectory.
    pub trajectory: &'a Trajectory,
}

/// A scan ready to register, and the instant its deskewed points refer to (its clock).
pub(crate) struct Placed {
    pub(crate) scan: PreparedScan,
    pub(crate) t_s: f64,
}

/// A scan as read, with what deskewing it needs.
pub(crate) enum Sweep {
    /// Without per-point times (or with deskewing off): its cloud, at its stamp.
    Untimed(lidarcal_core::PointCloud, f64),
    /// With them: the sweep, its middle's stamp, and its motion over the sweep (right
    /// perturbation) from its trajectory's velocity there.
    Timed(lidarcal_odometry::TimedScan, f64, Vec6),
}

/// Read scan `k` and find the motion that deskews it from its trajectory's velocity at its
/// sweep's middle (as the odometry's second pass does); `Ok(None)` when the trajectory does
/// not cover it.
pub(crate) fn sweep(
    scans: &Scans,
    k: usize,
    odometry: &OdometryParams,
    span: VelocitySpan,
) -> Result<Option<Sweep>, String> {
    sweep_moving(scans, k, odometry, |t_s| {
        span.velocity(scans.trajectory, t_s)
    })
}

/// Which poses of a trajectory give the velocity that deskews a scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VelocitySpan {
    /// The neighbouring poses (the odometry's own deskewing).
    Neighbours,
    /// The poses this far either side [s] (see [`Trajectory::velocity_over`]).
    HalfSpan(f64),
}

impl VelocitySpan {
    fn velocity(self, trajectory: &Trajectory, t_s: f64) -> Option<Vec6> {
        match self {
            Self::Neighbours => trajectory.velocity_at(t_s),
            Self::HalfSpan(h) => trajectory.velocity_over(t_s, h),
        }
    }
}

/// Read scan `k` and find the motion that deskews it from `velocity` (the sensor's body
/// velocity at an instant on its clock, right perturbation per second) at its sweep's middle.
fn sweep_moving(
    scans: &Scans,
    k: usize,
    odometry: &OdometryParams,
    velocity: impl Fn(f64) -> Option<Vec6>,
) -> Result<Option<Sweep>, String> {
    let read = scans.source.read(k).map_err(|e| e.to_string())?;
    let stamp = scans.source.stamp_s(k);
    let Some(timed) = Odometry::timed(odometry, &read.cloud) else {
        return Ok(Some(Sweep::Untimed(read.cloud, stamp)));
    };
    let t_s = timed
        .sweep_middle_s()
        .and_then(|m| sweep_stamp(stamp, m))
        .unwrap_or(stamp);
    let Some(velocity) = velocity(t_s) else {
        return Ok(None);
    };
    let motion = velocity * timed.sweep_span_s().unwrap_or(0.0);
    Ok(Some(Sweep::Timed(timed, t_s, motion)))
}

/// Read scan `k` and deskew it (see [`sweep`]), with its point covariances.
pub(crate) fn placed(
    scans: &Scans,
    k: usize,
    odometry: &OdometryParams,
    span: VelocitySpan,
) -> Result<Option<Placed>, String> {
    Ok(sweep(scans, k, odometry, span)?.map(|s| prepared(s, odometry)))
}

impl VelocitySpan {
    /// The span `span_s` [s] names: its neighbouring poses for 0.
    pub fn of(span_s: f64) -> Self {
        if span_s > 0.0 {
            Self::HalfSpan(0.5 * span_s)
        } else {
            Self::Neighbours
        }
    }
}

/// Read the other lidar's scan `k` and deskew it with the reference's motion at its instant,
/// carried into its frame by `a_from_b` (`Ad(b_from_a)` of the reference's body velocity):
/// the keyframe then rests on the reference's trajectory alone, which places the map too, and
/// not on the other lidar's own odometry, whose velocity is wrong wherever that lidar loses
/// its own map (a view mostly blocked), an error that lasts as long as the stretch does. Its
/// own trajectory's velocity where the reference's does not cover the instant.
fn placed_by_reference(
    (reference, other): (&Scans, &Scans),
    k: usize,
    (a_from_b, clock): (&Pose, Clock),
    odometry: &OdometryParams,
    span: VelocitySpan,
) -> Result<Option<Placed>, String> {
    Ok(sweep_by_reference(
        (reference.trajectory, other),
        k,
        (a_from_b, clock),
        odometry,
        span,
    )?
    .map(|s| prepared(s, odometry)))
}

/// [`sweep`] with the reference's motion carried through `a_from_b` (see
/// [`placed_by_reference`]).
pub(crate) fn sweep_by_reference(
    (reference, other): (&Trajectory, &Scans),
    k: usize,
    (a_from_b, clock): (&Pose, Clock),
    odometry: &OdometryParams,
    span: VelocitySpan,
) -> Result<Option<Sweep>, String> {
    let velocity = |t_s: f64| {
        velocity_by_reference(reference, (a_from_b, clock), t_s, span)
            .or_else(|| span.velocity(other.trajectory, t_s))
    };
    sweep_moving(other, k, odometry, velocity)
}

/// The other lidar's body velocity at `t_s` (its clock) as the reference's trajectory has it
/// through `a_from_b`: `world_from_b = world_from_a a_from_b` moves by `Exp(Ad(b_from_a) v_a)`.
fn velocity_by_reference(
    reference: &Trajectory,
    (a_from_b, clock): (&Pose, Clock),
    t_s: f64,
    span: VelocitySpan,
) -> Option<Vec6> {
    let v_a = span.velocity(reference, clock.reference_time(t_s))?;
    Some(se3::adjoint(&a_from_b.inverse()) * v_a)
}

/// A sweep deskewed (where it is timed) and prepared to register.
fn prepared(s: Sweep, odometry: &OdometryParams) -> Placed {
    match s {
        Sweep::Untimed(cloud, t_s) => Placed {
            scan: Odometry::prepare(odometry, &cloud),
            t_s,
        },
        Sweep::Timed(mut timed, t_s, motion) => Placed {
            scan: Odometry::deskew_timed(odometry, &mut timed, &motion, false),
            t_s,
        },
    }
}

/// What one keyframe gave.
#[derive(Clone, Debug)]
pub(crate) enum Outcome {
    /// `a_from_b` measured, with its covariance (right perturbation), and the reference's
    /// body velocity at the instant it was placed at (see [`crate::combine::Measured`]), and
    /// that instant on the reference's clock [s].
    Fit(Box<(Pose, Mat6, Vec6, f64)>),
    /// The trajectories do not cover the instant.
    Uncovered,
    /// The scan did not register to the map (too little overlap, no convergence).
    NoMatch,
    /// A scan could not be read (the reader's message).
    Unreadable(String),
}

/// Fewest correspondences, and fraction of the scan's points, a keyframe's match rests on.
pub(crate) const MIN_CORRESPONDENCES: usize = 100;
/// See [`MIN_CORRESPONDENCES`].
const MIN_MATCHED_FRACTION: f64 = 0.3;
/// The fine stages stop when a step is below this (norm of the right perturbation, metres and
/// radians alike: 0.1 mm / 0.006 deg), finer than the odometry's (a refinement is the last word).
const FINE_STEP_TOL: f64 = 1e-4;
/// The coarse map's voxels, in fine voxels (0.2 m -> 1 m).
const COARSE_VOXELS: f64 = 5.0;
/// The coarse stage registers every this-many-th point.
const COARSE_POINT_STRIDE: usize = 4;
/// Fewest reference scans in a local map.
const MIN_MAP_SCANS: usize = 3;
/// A translation the motion could not determine (a planar rig's height) is searched this far
/// on each side of where the motion held it [m] ...
const HELD_SEARCH_M: f64 = 1.0;
/// ... in steps of this [m] (a tenth of the 0.2 m map voxel: the score below falls by half
/// 3-4 cm off a floor).
const HELD_SEARCH_STEP_M: f64 = 0.02;
/// The search scores every this-many-th point of the scan.
const HELD_SEARCH_POINT_STRIDE: usize = 4;

/// The reference's scans whose points teach the view of it (see [`crate::place::View`]).
const VIEW_SCANS: usize = 3;
/// The keyframe's points judged by place, at most (evenly strided).
const PLACE_POINTS: usize = 400;
/// Candidate scans judged by place, at most (evenly strided over the span).
const PLACE_CANDIDATES: usize = 60;

/// The reference's scans outside `window` (already in the map, at `poses`, `seen` a few of
/// their sensor-frame points) within `params.map_span_s` of `t_a` that see the most of
/// `points` (b's, placed by `world_from_b`) which the window's scans do not
/// ([`crate::place::chosen`]), at most `params.map_extra_scans`.
fn by_place(
    reference: &Scans,
    stamps: &[f64],
    (window, poses, seen): (std::ops::Range<usize>, &[Pose], &[Vec<Vec3>]),
    points: &[Vec3],
    world_from_b: &Pose,
    (t_a, params): (f64, &RefineParams),
) -> Vec<usize> {
    if params.map_extra_scans == 0 || params.map_span_s <= params.window_s {
        return Vec::new();
    }
    let Some(view) = crate::place::View::learn(seen.iter().map(|s| s.as_slice())) else {
        return Vec::new();
    };
    let span = in_window(stamps, t_a - params.map_span_s, t_a + params.map_span_s);
    let outside: Vec<usize> = span.filter(|j| !window.contains(j)).collect();
    let stride = outside.len().div_ceil(PLACE_CANDIDATES).max(1);
    let half_period = reference.trajectory.median_step_s().unwrap_or(0.1) / 2.0;
    let candidates: Vec<(usize, Pose)> = outside
        .iter()
        .step_by(stride)
        .filter_map(|&j| {
            let pose = reference.trajectory.pose_at(stamps[j] + half_period)?;
            Some((j, pose))
        })
        .collect();
    let step = points.len().div_ceil(PLACE_POINTS).max(1);
    let world: Vec<Vec3> = points
        .iter()
        .step_by(step)
        .map(|p| (world_from_b * nalgebra::Point3::from(*p)).coords)
        .collect();
    let mut out = crate::place::chosen(&view, poses, &candidates, &world, params.map_extra_scans);
    out.sort_unstable();
    out
}

/// The reference's scans whose stamps fall in `[lo, hi]`.
fn in_window(stamps: &[f64], lo: f64, hi: f64) -> std::ops::Range<usize> {
    stamps.partition_point(|s| *s < lo)..stamps.partition_point(|s| *s <= hi)
}

/// Register the other lidar's scan `k` into the reference's local map at its instant.
#[allow(clippy::too_many_arguments)]
pub(crate) fn keyframe(
    reference: &Scans,
    reference_stamps: &[f64],
    other: &Scans,
    k: usize,
    (a_from_b, held): (&Pose, &[Vec6]),
    clock: Clock,
    odometry: &OdometryParams,
    params: &RefineParams,
) -> Outcome {
    let span = VelocitySpan::of(params.deskew_span_s);
    let b = match placed_by_reference((reference, other), k, (a_from_b, clock), odometry, span) {
        Ok(Some(b)) => b,
        Ok(None) => return Outcome::Uncovered,
        Err(e) => return Outcome::Unreadable(e),
    };
    // b's stamp t was taken at t - d (the offset there) on a's clock.
    let t_a = clock.reference_time(b.t_s);
    let Some(world_from_a) = reference.trajectory.pose_at(t_a) else {
        return Outcome::Uncovered;
    };
    let mut map = LocalMap::new(odometry);
    let mut scans = 0;
    // A sweep's stamp is its start: a sweep that started up to one period before the window
    // still has points in it.
    let period = 0.2;
    let window = in_window(
        reference_stamps,
        t_a - params.window_s - period,
        t_a + params.window_s,
    );
    let mut poses = Vec::new();
    let mut seen: Vec<Vec<Vec3>> = Vec::new();
    for j in window.clone() {
        let a = match placed(reference, j, odometry, span) {
            Ok(Some(a)) => a,
            Ok(None) => continue,
            Err(e) => return Outcome::Unreadable(e),
        };
        let Some(pose) = reference.trajectory.pose_at(a.t_s) else {
            continue;
        };
        map.insert(&a.scan, &pose);
        poses.push(pose);
        if seen.len() < VIEW_SCANS {
            seen.push(a.scan.points);
        }
        scans += 1;
    }
    // Then the scans that saw what b sees, by place (see `crate::place`).
    let extra = by_place(
        reference,
        reference_stamps,
        (window, &poses, &seen),
        &b.scan.points,
        &(world_from_a * a_from_b),
        (t_a, params),
    );
    for j in extra {
        let a = match placed(reference, j, odometry, span) {
            Ok(Some(a)) => a,
            Ok(None) => continue,
            Err(e) => return Outcome::Unreadable(e),
        };
        let Some(pose) = reference.trajectory.pose_at(a.t_s) else {
            continue;
        };
        map.insert(&a.scan, &pose);
        scans += 1;
    }
    if scans < MIN_MAP_SCANS {
        return Outcome::Uncovered;
    }
    let deskewed_through = a_from_b;
    let a_from_b = &search_held(&map.fine, &b.scan.points, &world_from_a, a_from_b, held);
    let Some(Registered {
        world_from_b,
        covariance,
        ..
    }) = register_into(
        &map,
        &b.scan,
        &(world_from_a * a_from_b),
        params,
        MIN_MATCHED_FRACTION,
    )
    else {
        return Outcome::NoMatch;
    };
    // The scan was deskewed through the extrinsic it started from; where the match moved far
    // from it (a held height searched, a rotation the motion could not tell), the deskewing's
    // lever and axes were wrong by as much: deskewed through the match's, matched again.
    let matched = world_from_a.inverse() * world_from_b;
    let (world_from_b, covariance) = if moved_far(deskewed_through, &matched) {
        let again =
            match placed_by_reference((reference, other), k, (&matched, clock), odometry, span) {
                Ok(Some(b)) => b,
                Ok(None) => return Outcome::Uncovered,
                Err(e) => return Outcome::Unreadable(e),
            };
        match register_into(
            &map,
            &again.scan,
            &world_from_b,
            params,
            MIN_MATCHED_FRACTION,
        ) {
            Some(r) => (r.world_from_b, r.covariance),
            None => return Outcome::NoMatch,
        }
    } else {
        (world_from_b, covariance)
    };
    let velocity = if params.estimate_offset {
        reference
            .trajectory
            .velocity_at(t_a)
            .unwrap_or_else(Vec6::zeros)
    } else {
        Vec6::zeros()
    };
    Outcome::Fit(Box::new((
        world_from_a.inverse() * world_from_b,
        covariance,
        velocity,
        t_a,
    )))
}

/// The reference lidar's local map: its scans' Gaussian voxels at the refinement's map voxel,
/// and a coarse copy at [`COARSE_VOXELS`] of it for a wider basin.
pub(crate) struct LocalMap {
    pub(crate) fine: GaussianMap,
    coarse: GaussianMap,
}

impl LocalMap {
    /// An empty map at `odometry`'s map voxel (the refinement's, see [`crate::refine`]).
    pub(crate) fn new(odometry: &OdometryParams) -> Self {
        let fine = GaussianMap::new(odometry.map_voxel_m, odometry.max_points_per_voxel)
            .with_closer_view(odometry.closer_view_fraction);
        let coarse = GaussianMap::new(
            COARSE_VOXELS * odometry.map_voxel_m,
            odometry.max_points_per_voxel * 9,
        )
        .with_closer_view(odometry.closer_view_fraction)
        .without_normals();
        Self { fine, coarse }
    }

    /// Add a prepared scan seen at `world_from_sensor`.
    pub(crate) fn insert(&mut self, scan: &PreparedScan, world_from_sensor: &Pose) {
        self.fine
            .insert(&scan.points, &scan.covs, world_from_sensor);
        self.coarse
            .insert(&scan.points, &scan.covs, world_from_sensor);
    }
}

/// A keyframe is deskewed again through its match's extrinsic when the match moved this far
/// from the one it was deskewed through [m] ...
const REDESKEW_M: f64 = 0.01;
/// ... or turned this far [deg] (below both, at 1 rad/s, the error left at a 0.1 s sweep's
/// ends is under 0.5 mm and 0.03 deg).
const REDESKEW_DEG: f64 = 0.5;

/// Whether `matched` is far enough from `deskewed_through` to deskew again (see
/// [`REDESKEW_M`]).
fn moved_far(deskewed_through: &Pose, matched: &Pose) -> bool {
    let d = deskewed_through.inverse() * matched;
    d.translation.vector.norm() > REDESKEW_M || d.rotation.angle().to_degrees() > REDESKEW_DEG
}

/// What [`register_into`] found.
pub(crate) struct Registered {
    /// `world_from_b`.
    pub(crate) world_from_b: Pose,
    /// Its clustered covariance (right perturbation).
    pub(crate) covariance: Mat6,
    /// The scan's points that found a voxel within the final correspondence distance.
    pub(crate) matched: usize,
    /// The scan's points.
    pub(crate) points: usize,
}

/// Register the other lidar's prepared `scan` into `map` from `start` (`world_from_b`): the
/// coarse map first, then the fine one at twice and at once the correspondence distance.
/// `None` when it did not register: no convergence, fewer than [`MIN_CORRESPONDENCES`]
/// correspondences, or fewer than `min_matched_fraction` of the scan's points matched.
pub(crate) fn register_into(
    map: &LocalMap,
    scan: &PreparedScan,
    start: &Pose,
    params: &RefineParams,
    min_matched_fraction: f64,
) -> Option<Registered> {
    let c = params.max_correspondence_m;
    let stage = |m: f64| VgicpParams {
        max_correspondence_m: m,
        kernel_scale_m2: (m / 3.0).powi(2),
        max_iterations: 50,
        step_tol: FINE_STEP_TOL,
        parallel: true,
    };
    let (points, covs) = (&scan.points, &scan.covs);
    // Coarse first: a direction the motion could not determine (a planar rig's height) starts
    // at a default that may be decimetres off, beyond the fine voxels' reach (a point finds
    // only the voxels around it), where the floor's points would match nothing and the height
    // would stay where it started.
    let (sub_points, sub_covs): (Vec<_>, Vec<_>) = points
        .iter()
        .zip(covs)
        .step_by(COARSE_POINT_STRIDE)
        .map(|(p, c)| (*p, *c))
        .unzip();
    let coarse_voxel = map.coarse.voxel_m();
    let coarse_match = register_to_map(
        &map.coarse,
        &sub_points,
        &sub_covs,
        start,
        &VgicpParams {
            max_correspondence_m: coarse_voxel,
            kernel_scale_m2: (coarse_voxel / 3.0).powi(2),
            max_iterations: 20,
            step_tol: 1e-4,
            parallel: true,
        },
    );
    let from = if coarse_match.count >= MIN_CORRESPONDENCES / COARSE_POINT_STRIDE {
        coarse_match.world_from_sensor
    } else {
        *start
    };
    let middle = register_to_map(&map.fine, points, covs, &from, &stage(2.0 * c));
    let fine = register_to_map(
        &map.fine,
        points,
        covs,
        &middle.world_from_sensor,
        &stage(c),
    );
    if !fine.converged
        || fine.count < MIN_CORRESPONDENCES
        || (fine.count as f64) < min_matched_fraction * points.len() as f64
    {
        return None;
    }
    let covariance =
        clustered_covariance(&map.fine, points, covs, &fine.world_from_sensor, &stage(c))?;
    covariance
        .iter()
        .all(|v| v.is_finite())
        .then_some(Registered {
            world_from_b: fine.world_from_sensor,
            covariance,
            matched: fine.count,
            points: points.len(),
        })
}

/// `a_from_b` moved along each `held` direction that is a translation (right perturbation;
/// rotations are left) to where the scan's points lie best on the map's surfaces, searched
/// over [`HELD_SEARCH_M`] on each side. The motion held such a direction at its prior (a planar
/// rig's height at 0, say), which may be decimetres off: from there neither the coarse map nor
/// the fine one reaches the floor (the simulated hall: 25 cm off, the keyframes ended 10 cm
/// off with a tilted rotation). The score is each point's Gaussian likelihood under its
/// nearest voxel, `exp(-d^2 / 2)` with `d^2` the voxel's Mahalanobis distance (its
/// plane-like covariance makes that the distance to its surface); the best of the grid, the
/// nearest to the start on a tie.
pub(crate) fn search_held(
    map: &GaussianMap,
    points: &[Vec3],
    world_from_a: &Pose,
    a_from_b: &Pose,
    held: &[Vec6],
) -> Pose {
    let mut best_pose = *a_from_b;
    let sub: Vec<Vec3> = points
        .iter()
        .step_by(HELD_SEARCH_POINT_STRIDE)
        .copied()
        .collect();
    let score = |a_from_b: &Pose| -> f64 {
        let world_from_b = world_from_a * a_from_b;
        sub.iter()
            .map(|p| {
                let q = (world_from_b * nalgebra::Point3::from(*p)).coords;
                map.nearest_keyed(&q).map_or(0.0, |(_, v)| {
                    let e = q - v.mean;
                    (-0.5 * e.dot(&(v.info * e))).exp()
                })
            })
            .sum()
    };
    let steps = (HELD_SEARCH_M / HELD_SEARCH_STEP_M).round() as i64;
    for u in held {
        let (t, r) = (u.fixed_rows::<3>(0), u.fixed_rows::<3>(3));
        if t.norm() < 1e-9 || r.norm() > 1e-6 * t.norm() {
            continue;
        }
        let dir = t.normalize();
        let from = best_pose;
        let mut best = (score(&from), from);
        // Outward from the start, so that on a tie the nearest wins.
        for k in (1..=steps).flat_map(|k| [k, -k]) {
            let s = k as f64 * HELD_SEARCH_STEP_M;
            let shift = Vec6::new(dir.x * s, dir.y * s, dir.z * s, 0.0, 0.0, 0.0);
            let candidate = from * se3::exp(&shift);
            let v = score(&candidate);
            if v > best.0 {
                best = (v, candidate);
            }
        }
        best_pose = best.1;
    }
    best_pose
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::Mat3;

    /// A floor in the reference's map at z = 0 and the other lidar's floor points 0.25 m
    /// below its origin: held at height 0, the search finds +0.25 m, to a step.
    #[test]
    fn the_search_finds_a_held_height_from_the_floor() {
        let mut map = GaussianMap::new(0.2, 20);
        let floor_cov = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, 1e-3));
        let grid = |z: f64| -> Vec<Vec3> {
            (0..60)
                .flat_map(|i| (0..60).map(move |j| (i, j)))
                .map(|(i, j)| Vec3::new(-3.0 + 0.1 * i as f64, -3.0 + 0.1 * j as f64, z))
                .collect()
        };
        let floor = grid(0.0);
        map.insert(&floor, &vec![floor_cov; floor.len()], &Pose::identity());
        let scan: Vec<Vec3> = grid(-0.25)
            .iter()
            .map(|p| p + Vec3::new(0.03, 0.05, 0.0))
            .collect();
        let z = Vec6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        let found = search_held(&map, &scan, &Pose::identity(), &Pose::identity(), &[z]);
        assert!(
            (found.translation.vector.z - 0.25).abs() <= HELD_SEARCH_STEP_M / 2.0 + 1e-9,
            "{}",
            found.translation.vector
        );
        assert!(found.translation.vector.xy().norm() < 1e-12);
        // No held direction, or a held rotation: nothing moves.
        let yaw = Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        for held in [&[][..], &[yaw][..]] {
            let same = search_held(&map, &scan, &Pose::identity(), &Pose::identity(), held);
            assert_eq!(same, Pose::identity());
        }
    }

    /// The reference turns and climbs; the other lidar, 0.6 m out on a lever and turned, is
    /// deskewed with the reference's motion carried through the extrinsic: its body velocity
    /// is what the rigid rig's own poses say, on its own clock (12 ms behind).
    #[test]
    fn the_reference_motion_is_carried_to_the_other_lidar() {
        let motion = Vec6::new(1.0, 0.1, 0.2, 0.05, -0.1, 0.8);
        let world_from_a = |t: f64| se3::exp(&(motion * t));
        let reference = Trajectory {
            poses: (0..=100)
                .map(|i| {
                    let t_s = 0.01 * i as f64;
                    lidarcal_core::StampedPose {
                        t_s,
                        world_from_sensor: world_from_a(t_s),
                    }
                })
                .collect(),
        };
        let a_from_b = se3::exp(&Vec6::new(0.6, -0.2, 0.3, 0.4, 0.2, -1.1));
        let clock = Clock::constant(0.012);
        let t_b = 0.5;
        let t_a = clock.reference_time(t_b);
        let h = 1e-5;
        let expected = se3::log(
            &((world_from_a(t_a) * a_from_b).inverse() * world_from_a(t_a + h) * a_from_b),
        ) / h;
        let found = velocity_by_reference(
            &reference,
            (&a_from_b, clock),
            t_b,
            VelocitySpan::Neighbours,
        )
        .expect("covered");
        assert!(
            (found - expected).norm() < 1e-4,
            "{found} against {expected}"
        );
        // The reference's own velocity is not it (the lever and the turn matter).
        assert!((motion - expected).norm() > 0.3);
        assert!(velocity_by_reference(
            &reference,
            (&a_from_b, clock),
            5.0,
            VelocitySpan::Neighbours
        )
        .is_none());
    }
}
