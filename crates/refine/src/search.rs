//! A start for the keyframes that does not rest on the motion's answer: at a few keyframes
//! the other lidar's scan is searched over every orientation against the reference's local
//! map there (the snapshot's search, [`crate::search_snapshot`]), and the basin most of them
//! agree on is kept.
//!
//! A straight drive leaves the rotation about the travel to the noise (a real car, 9 m in
//! 5.6 s: the motion's answer 160 deg off about it); from there no keyframe registers. The
//! search needs only that the lidars see common surfaces.

use crate::keyframe::{placed, Scans, VelocitySpan};
use crate::params::RefineParams;
use crate::snapshot::{search_snapshot, DISTINCT_DEG, DISTINCT_M};
use crate::Clock;
use lidarcal_core::{PointCloud, Pose};
use lidarcal_odometry::OdometryParams;

/// Keyframes searched, at most (evenly spread over the picks).
pub(crate) const SEARCHED_KEYFRAMES: usize = 6;
/// A guess's translation farther than this from the reference's origin [m] is searched from
/// the origin as well.
const SECOND_START_M: f64 = 0.5;
/// A rival basin that this share of the searched keyframes or more agree on, beside the
/// best's, makes the result ambiguous.
const RIVAL_SHARE: f64 = 0.75;

/// What the search found.
#[derive(Clone, Debug, PartialEq)]
pub struct Basin {
    /// The start it gives (`a_from_b`): the keyframes' estimate at the medoid of the basin
    /// most of them agree on.
    pub a_from_b: Pose,
    /// Keyframes searched, and those whose best match fell in this basin.
    pub searched: usize,
    /// See [`Basin::searched`].
    pub agree: usize,
    /// The best other basin and how many keyframes fell in it, when as many as
    /// [`RIVAL_SHARE`] of the agreeing ones did: the overlap cannot tell the two apart.
    pub rival: Option<(Pose, usize)>,
}

/// The reference's scans within `window_s` of `t_a`, in the reference's frame at `t_a`.
fn local_cloud(
    reference: &Scans,
    stamps: &[f64],
    t_a: f64,
    world_from_a: &Pose,
    (odometry, params): (&OdometryParams, &RefineParams),
) -> PointCloud {
    let lo = stamps.partition_point(|s| *s < t_a - params.window_s - 0.2);
    let hi = stamps.partition_point(|s| *s <= t_a + params.window_s);
    let a_from_world = world_from_a.inverse();
    let mut points = Vec::new();
    for j in lo..hi {
        let Ok(Some(a)) = placed(reference, j, odometry, VelocitySpan::Neighbours) else {
            continue;
        };
        let Some(pose) = reference.trajectory.pose_at(a.t_s) else {
            continue;
        };
        let a_from_j = a_from_world * pose;
        points.extend(
            a.scan
                .points
                .iter()
                .map(|p| (a_from_j * nalgebra::Point3::from(*p)).coords),
        );
    }
    PointCloud::from_points(points)
}

/// Search `other`'s scans at up to [`SEARCHED_KEYFRAMES`] of `picks` over every orientation
/// (from `guess`'s translation) against the reference's local map, and keep the basin most
/// agree on; `None` when none registers.
pub(crate) fn search_start(
    (reference, stamps): (&Scans, &[f64]),
    other: &Scans,
    picks: &[usize],
    (guess, clock): (&Pose, Clock),
    (odometry, params): (&OdometryParams, &RefineParams),
) -> Option<Basin> {
    let n = picks.len().min(SEARCHED_KEYFRAMES);
    let chosen: Vec<usize> = (0..n)
        .map(|i| picks[(2 * i + 1) * picks.len() / (2 * n)])
        .collect();
    let mut found: Vec<Pose> = Vec::new();
    for k in chosen {
        let Ok(Some(b)) = placed(other, k, odometry, VelocitySpan::Neighbours) else {
            continue;
        };
        let t_a = clock.reference_time(b.t_s);
        let Some(world_from_a) = reference.trajectory.pose_at(t_a) else {
            continue;
        };
        let map = local_cloud(reference, stamps, t_a, &world_from_a, (odometry, params));
        let scan = PointCloud::from_points(b.scan.points);
        // From the guess's translation, and, where that is far from the reference's origin (a
        // motion that could not tell the translation puts it anywhere), from the origin too:
        // the better match of the two.
        let mut starts = vec![*guess];
        if guess.translation.vector.norm() > SECOND_START_M {
            starts.push(Pose::from_parts(Default::default(), guess.rotation));
        }
        let best = starts
            .iter()
            .filter_map(|g| search_snapshot(&map, &scan, Some(g), odometry, params))
            .max_by_key(|s| s.best.matched);
        if let Some(s) = best {
            found.push(s.best.a_from_b);
        }
    }
    basin(&found, n)
}

/// The basin of `found` (one estimate a searched keyframe) that most agree on (within
/// [`DISTINCT_DEG`] and [`DISTINCT_M`] of its medoid), and its rival.
fn basin(found: &[Pose], searched: usize) -> Option<Basin> {
    let near = |a: &Pose, b: &Pose| {
        let d = a.inverse() * b;
        d.rotation.angle().to_degrees() <= DISTINCT_DEG && d.translation.vector.norm() <= DISTINCT_M
    };
    let support = |c: &Pose| found.iter().filter(|f| near(c, f)).count();
    let (best, agree) = found
        .iter()
        .map(|c| (*c, support(c)))
        .max_by_key(|(_, n)| *n)?;
    let rival = found
        .iter()
        .filter(|c| !near(&best, c))
        .map(|c| {
            (
                *c,
                found
                    .iter()
                    .filter(|f| !near(&best, f) && near(c, f))
                    .count(),
            )
        })
        .max_by_key(|(_, n)| *n)
        .filter(|(_, n)| *n as f64 >= RIVAL_SHARE * agree as f64);
    Some(Basin {
        a_from_b: best,
        searched,
        agree,
        rival,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{se3, Vec6};

    /// Five keyframes agree on one pose (to a few millimetres), one found a pose half a turn
    /// away: the five's basin, no rival. Three against three: a rival.
    #[test]
    fn the_basin_most_keyframes_agree_on_is_kept() {
        let truth = se3::exp(&Vec6::new(0.3, 0.0, -0.45, 0.0, 0.15, 0.0));
        let off = truth * se3::exp(&Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, 3.0));
        let jitter = |i: usize| {
            truth * se3::exp(&(Vec6::new(1.0, -1.0, 0.5, 0.0, 0.0, 0.1) * (0.002 * i as f64)))
        };
        let mut found: Vec<Pose> = (0..5).map(jitter).collect();
        found.push(off);
        let b = basin(&found, 6).expect("a basin");
        assert_eq!(b.agree, 5);
        assert!(b.rival.is_none());
        assert!(se3::log(&(truth.inverse() * b.a_from_b)).norm() < 0.02);
        let split: Vec<Pose> = (0..3).map(jitter).chain([off, off, off]).collect();
        let b = basin(&split, 6).expect("a basin");
        assert_eq!(b.rival.map(|r| r.1), Some(3));
        assert!(basin(&[], 6).is_none());
    }
}
