//! A parked rig: the other lidar's one scan registered into the reference lidar's one scan,
//! both taken at the same instant, from a guess ([`register_snapshot`]) or from none
//! ([`search_snapshot`]: a search over every orientation).

use crate::keyframe::{register_into, LocalMap};
use crate::params::RefineParams;
use lidarcal_core::{so3, PointCloud, Pose, Vec3};
use lidarcal_odometry::gaussian_map::GaussianMap;
use lidarcal_odometry::vgicp::{register_to_map, VgicpParams};
use lidarcal_odometry::{Odometry, OdometryParams, PreparedScan};
use nalgebra::{Translation3, UnitQuaternion};
use rayon::prelude::*;

/// `a_from_b` measured at one instant (see [`register_snapshot`]).
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// The other lidar in the reference's frame.
    pub a_from_b: Pose,
    /// The other scan's points (downsampled) that found the reference's surfaces.
    pub matched: usize,
    /// The other scan's points (downsampled).
    pub points: usize,
}

impl Snapshot {
    /// The share of the other scan's points that found the reference's surfaces.
    pub fn matched_fraction(&self) -> f64 {
        self.matched as f64 / self.points.max(1) as f64
    }
}

/// `a_from_b` measured at one instant, from the guess `a_from_b`: the other lidar's scan
/// `other` registered into the reference lidar's scan `reference`, both taken at the same
/// time (a parked rig). The stages of one keyframe of [`crate::refine`], with the reference's
/// one scan as the map, at the refinement's voxels and neighbourhoods and `odometry`'s range
/// filter; the scans are taken as they are (no deskewing). One scan of the reference covers
/// only its own view, so a share of the other's points matching nothing is the scene's
/// overlap, not a failed match: the share is reported ([`Snapshot::matched`]), and only a
/// match on fewer than 100 points, or one that does not converge, is refused (`None`: too
/// little overlap, or a guess outside the basin).
///
/// No covariance is given: the match's own (its clustered sandwich) states 2-4 mm and
/// 0.01-0.03 deg on PJLab's parked car (`tests/pjlab_snapshots.rs`), where its three scenes'
/// estimates of one rig differ by 0.7-4 cm and 0.08-0.26 deg. Several snapshots' spread is
/// the uncertainty; a recording's keyframes ([`crate::refine`]) measure it.
pub fn register_snapshot(
    reference: &PointCloud,
    other: &PointCloud,
    a_from_b: &Pose,
    odometry: &OdometryParams,
    params: &RefineParams,
) -> Option<Snapshot> {
    Matcher::new(reference, other, odometry, params).register(a_from_b)
}

/// The reference's scan as a map and the other's prepared, at the refinement's voxels, for
/// registering from several starts.
struct Matcher<'a> {
    map: LocalMap,
    other: PreparedScan,
    params: &'a RefineParams,
}

impl<'a> Matcher<'a> {
    fn new(
        reference: &PointCloud,
        other: &PointCloud,
        odometry: &OdometryParams,
        params: &'a RefineParams,
    ) -> Self {
        let odometry = crate::at_refinement_voxels(odometry, params);
        let mut map = LocalMap::new(&odometry);
        map.insert(&Odometry::prepare(&odometry, reference), &Pose::identity());
        Self {
            map,
            other: Odometry::prepare(&odometry, other),
            params,
        }
    }

    fn register(&self, a_from_b: &Pose) -> Option<Snapshot> {
        let r = register_into(&self.map, &self.other, a_from_b, self.params, 0.0)?;
        Some(Snapshot {
            a_from_b: r.world_from_b,
            matched: r.matched,
            points: r.points,
        })
    }
}

/// The search's map voxel [m]: a basin of about 30 deg and half a metre (PJLab's parked car,
/// `tests/pjlab_snapshots.rs`), which the grid of starts ([`search_starts`]) covers.
pub const SEARCH_VOXEL_M: f64 = 1.0;
/// Directions of the other lidar's z axis among the starts (a Fibonacci sphere: neighbours
/// about 36 deg apart).
pub const SEARCH_AXES: usize = 32;
/// Turns about each axis among the starts (30 deg apart).
pub const SEARCH_TURNS: usize = 12;
/// The search registers every this many of the other scan's points (at half its voxel).
pub const SEARCH_POINT_STRIDE: usize = 2;
/// The best coarse matches of distinct basins that are registered in full.
pub const SEARCH_CANDIDATES: usize = 6;
/// Two results at least this far apart in rotation [deg] or translation [m] are two basins.
pub const DISTINCT_DEG: f64 = 5.0;
/// See [`DISTINCT_DEG`].
pub const DISTINCT_M: f64 = 0.2;

/// What [`search_snapshot`] found.
#[derive(Clone, Debug)]
pub struct Searched {
    /// The match with the largest share of the other scan's points on the reference's
    /// surfaces.
    pub best: Snapshot,
    /// The best match of another basin (at least [`DISTINCT_DEG`] or [`DISTINCT_M`] from
    /// `best`): when it matches nearly as many points, the scene cannot tell the two apart (a
    /// corridor seen end-on, a symmetric room).
    pub runner_up: Option<Snapshot>,
    /// Starts tried.
    pub starts: usize,
}

/// The starts of [`search_snapshot`]: every orientation, [`SEARCH_AXES`] directions of the
/// other lidar's z axis times [`SEARCH_TURNS`] turns about it, at `translation`; the guess's
/// own orientation first when there is one.
pub fn search_starts(guess: Option<&Pose>) -> Vec<Pose> {
    let translation = guess.map_or_else(Vec3::zeros, |g| g.translation.vector);
    let mut out: Vec<Pose> = guess.into_iter().copied().collect();
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..SEARCH_AXES {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / SEARCH_AXES as f64;
        let r = (1.0 - z * z).sqrt();
        let axis = Vec3::new(
            r * (golden * i as f64).cos(),
            r * (golden * i as f64).sin(),
            z,
        );
        let tilt = UnitQuaternion::rotation_between(&Vec3::z(), &axis).unwrap_or_else(|| {
            // The axis points straight down: half a turn about x.
            UnitQuaternion::from_scaled_axis(Vec3::x() * std::f64::consts::PI)
        });
        for k in 0..SEARCH_TURNS {
            let turn =
                so3::exp(&(Vec3::z() * (k as f64 * std::f64::consts::TAU / SEARCH_TURNS as f64)));
            out.push(Pose::from_parts(
                Translation3::from(translation),
                tilt * turn,
            ));
        }
    }
    out
}

/// `a_from_b` of a parked rig without a usable guess: the other lidar's scan registered into
/// the reference's from every start of [`search_starts`] against a coarse map
/// ([`SEARCH_VOXEL_M`]), the best [`SEARCH_CANDIDATES`] basins by the points they match then
/// registered in full ([`register_snapshot`]), and the one matching the largest share of the
/// other scan's points kept, with the best of the others for comparison. `guess` (optional)
/// gives the starts' translation and one more start; a rig whose lidars sit more than about
/// half a metre from where the guess (or, without one, the reference lidar) puts them may be
/// missed. `None` when no start registers.
pub fn search_snapshot(
    reference: &PointCloud,
    other: &PointCloud,
    guess: Option<&Pose>,
    odometry: &OdometryParams,
    params: &RefineParams,
) -> Option<Searched> {
    let coarse = OdometryParams {
        scan_voxel_m: SEARCH_VOXEL_M / 2.0,
        map_voxel_m: SEARCH_VOXEL_M,
        covariance_cell_m: SEARCH_VOXEL_M,
        ..odometry.clone()
    };
    let mut map = GaussianMap::new(SEARCH_VOXEL_M, coarse.max_points_per_voxel * 9);
    let prepared = Odometry::prepare(&coarse, reference);
    map.insert(&prepared.points, &prepared.covs, &Pose::identity());
    // Every other point of the other's: the search needs the basin, not the last millimetre.
    let prepared_other = Odometry::prepare(&coarse, other);
    let (points, covs): (Vec<_>, Vec<_>) = prepared_other
        .points
        .iter()
        .zip(&prepared_other.covs)
        .step_by(SEARCH_POINT_STRIDE)
        .map(|(p, c)| (*p, *c))
        .unzip();
    let stage = |m: f64, iterations: usize| VgicpParams {
        max_correspondence_m: m,
        kernel_scale_m2: (m / 3.0).powi(2),
        max_iterations: iterations,
        step_tol: 1e-3,
        parallel: false,
    };
    let starts = search_starts(guess);

    let mut coarse_matches: Vec<(usize, Pose)> = starts
        .par_iter()
        .map(|start| {
            let wide = register_to_map(
                &map,
                &points,
                &covs,
                start,
                &stage(2.0 * SEARCH_VOXEL_M, 20),
            );
            let m = register_to_map(
                &map,
                &points,
                &covs,
                &wide.world_from_sensor,
                &stage(SEARCH_VOXEL_M, 10),
            );
            (m.count, m.world_from_sensor)
        })
        .collect();
    // The most points first; a tie by the start's order (deterministic at any thread count).
    coarse_matches.sort_by_key(|m| std::cmp::Reverse(m.0));
    let mut candidates: Vec<Pose> = Vec::new();
    for (_, pose) in &coarse_matches {
        if candidates.len() == SEARCH_CANDIDATES {
            break;
        }
        if candidates.iter().all(|c| distinct(c, pose)) {
            candidates.push(*pose);
        }
    }
    let matcher = Matcher::new(reference, other, odometry, params);
    let mut found: Vec<Snapshot> = candidates
        .par_iter()
        .filter_map(|c| matcher.register(c))
        .collect();
    found.sort_by_key(|s| std::cmp::Reverse(s.matched));
    let mut found = found.into_iter();
    let best = found.next()?;
    let runner_up = found.find(|s| distinct(&s.a_from_b, &best.a_from_b));
    Some(Searched {
        best,
        runner_up,
        starts: starts.len(),
    })
}

/// Whether two poses are two basins ([`DISTINCT_DEG`], [`DISTINCT_M`]).
fn distinct(a: &Pose, b: &Pose) -> bool {
    let d = a.inverse() * b;
    d.rotation.angle().to_degrees() > DISTINCT_DEG || d.translation.vector.norm() > DISTINCT_M
}
