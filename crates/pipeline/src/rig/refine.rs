//! The map refinement of every lidar against the reference, fused into the joint estimate
//! (three or more lidars) or the pair's (see [`super::map_refine`]).

use super::inputs::Lidar;
use super::joint::{JointEstimate, Mat7};
use super::map_refine::{refine_lidar, Fused, LidarScans, RigState, CHI2_99};
use super::pairs::offset_joint;
use super::{LidarSource, PairOutcome};
use crate::calibrate::Track;
use crate::clock::{ClockModel, TimeStatus};
use crate::config::Config;
use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use lidarcal_core::{Mat6, Vec6};
use lidarcal_refine::{Clock, Refined};

/// What the map refinement of one lidar did.
#[derive(Clone, Debug)]
pub struct MapRefinement {
    /// Keyframes tried.
    pub keyframes: usize,
    /// Keyframes in the estimate.
    pub used: usize,
    /// Keyframes down-weighted as outliers.
    pub outliers: usize,
    /// How far the fusion moved the extrinsic (right perturbation, x y z rx ry rz).
    pub correction: Vec6,
    /// The map estimate's own standard deviations (same axes).
    pub map_std: Vec6,
    /// The map estimate itself (`ref_from_k`), its clock offset and that offset's std [s].
    pub map_estimate: (lidarcal_core::Pose, f64, f64),
    /// The fused clock offset's std [s].
    pub offset_std_s: f64,
    /// See [`lidarcal_core::result::MapEstimateJson::overlap_share`].
    pub overlap_share: [f64; 7],
    /// The motion's and the map's estimates contradict each other (beyond the 99% quantile,
    /// fewer than half the keyframes registered): not fused, and the result names every part
    /// NOT determined.
    pub contradicted: bool,
    /// How the map's estimate of the translation moves with its offset (the regression of
    /// one on the other in its covariance), in the parent's axes [m/s]: at constant velocity,
    /// the travel (an offset error and a shift along the travel are one direction).
    pub offset_lever_m_per_s: lidarcal_core::Vec3,
    /// Directions the motion could not determine that the map did (translations: a planar
    /// rig's height), right perturbation, with the fused standard deviation along each.
    pub recovered: Vec<(Vec6, f64)>,
    /// The motion's and the map's disagreement (squared Mahalanobis distance) ...
    pub disagreement: f64,
    /// ... over this many directions, and the factor the motion's covariance was scaled by.
    pub directions: usize,
    /// See [`lidarcal_core::result::MapEstimateJson::motion_scale`].
    pub motion_scale: f64,
    /// What each keyframe in the map's estimate measured (for the mount over time).
    pub measurements: Vec<lidarcal_refine::KeyframeMeasurement>,
}

/// Refine every lidar with scans against the reference's, fuse each into the rig's state, and
/// write the state back to the joint estimate or the pair: each lidar's refinement (`None`
/// for the reference, and where it did not run).
pub(crate) fn refine_rig(
    (lidars, tracks): (&[Lidar<'_>], &[Track]),
    pairwise: &mut [PairOutcome],
    joint: Option<&mut JointEstimate>,
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<Vec<Option<MapRefinement>>, PipelineError> {
    let mut state = initial_state(pairwise, joint.as_deref());
    let mut out = vec![None; lidars.len()];
    let Some(reference_scans) = scans_of(&lidars[0])? else {
        return Ok(out);
    };
    let reference = scans_for(&lidars[0], reference_scans.as_ref(), &tracks[0]);
    for k in 1..lidars.len() {
        let Some(other_scans) = scans_of(&lidars[k])? else {
            continue;
        };
        let other = scans_for(&lidars[k], other_scans.as_ref(), &tracks[k]);
        let Some(pair) = pairwise.iter().find(|p| p.i == 0 && p.j == k) else {
            continue;
        };
        let held = held_of(pair);
        // An offset the motion could not tell (a straight drive's correlation of noise, seconds
        // off) is no start for the keyframes: they start where the stamps say the clocks
        // agree (`association.time_offset_s`), and their clock rounds move it.
        let start_s = match pair.calibration.time.status {
            TimeStatus::Unobservable { .. } => config.association.time_offset_s,
            _ => state.offsets_s[k - 1],
        };
        let clock = refine_clock(&pair.calibration.time, start_s);
        let odometry = refine_odometry(&tracks[0], &tracks[k], config);
        let Some(r) = refine_lidar(
            &reference,
            &other,
            (&state.ref_from[k - 1], clock, &held),
            (&odometry, &config.refine),
            diagnostics,
        ) else {
            continue;
        };
        out[k] = fuse_one(
            &mut state,
            k,
            (&r, &held),
            (&lidars[k].name, &lidars[0].name),
            diagnostics,
        );
    }
    write_back(&state, pairwise, joint);
    Ok(out)
}

/// The rig's state the refinements fuse into: the joint estimate's, or the one pair's.
fn initial_state(pairwise: &[PairOutcome], joint: Option<&JointEstimate>) -> RigState {
    match joint {
        Some(e) => RigState {
            ref_from: e.ref_from[1..].to_vec(),
            offsets_s: e.offsets_s[1..].to_vec(),
            covariance: e.covariance.clone(),
        },
        None => {
            let c = &pairwise[0].calibration;
            let p = offset_joint(c);
            RigState {
                ref_from: vec![c.solution.a_from_b],
                offsets_s: vec![c.time.offset_s],
                covariance: nalgebra::DMatrix::from_fn(7, 7, |r, s| p[(r, s)]),
            }
        }
    }
}

/// The fused state back where the results come from.
fn write_back(state: &RigState, pairwise: &mut [PairOutcome], joint: Option<&mut JointEstimate>) {
    match joint {
        Some(e) => {
            e.ref_from[1..].copy_from_slice(&state.ref_from);
            e.offsets_s[1..].copy_from_slice(&state.offsets_s);
            e.covariance = state.covariance.clone();
        }
        None => {
            let c = &mut pairwise[0].calibration;
            let p = Mat7::from_fn(|r, s| state.covariance[(r, s)]);
            c.solution.a_from_b = state.ref_from[0];
            c.solution.covariance = Mat6::from_fn(|r, s| p[(r, s)]);
            if c.time.variance_s2() > 0.0 {
                c.time.set_offset_from(state.offsets_s[0], &p);
            }
        }
    }
}

/// A lidar's scans as the refinement reads them.
fn scans_for<'a>(
    lidar: &'a Lidar<'_>,
    source: &'a dyn lidarcal_odometry::ScanSource,
    track: &'a Track,
) -> LidarScans<'a> {
    LidarScans {
        name: &lidar.name,
        source,
        random_access: matches!(lidar.source, LidarSource::Scans(_)),
        trajectory: &track.trajectory,
    }
}

/// The directions the pair held (right perturbation).
fn held_of(pair: &PairOutcome) -> Vec<Vec6> {
    pair.calibration
        .solution
        .observability
        .unobservable
        .iter()
        .map(|d| d.direction)
        .collect()
}

/// Fuse lidar `k`'s refinement `r` into `state`, with a warning where it cannot be fused or
/// where the motion's and the map's estimates disagree beyond the chi-square 99% quantile.
fn fuse_one(
    state: &mut RigState,
    k: usize,
    (r, held): (&Refined, &[Vec6]),
    (name, reference): (&str, &str),
    diagnostics: &mut Diagnostics,
) -> Option<MapRefinement> {
    // The map speaks for every held direction it determines (a planar rig's height, which
    // the keyframes searched; a rotation a straight drive leaves open, from keyframes that
    // registered from the global search or agreed on the motion's value); the rest stay held.
    let still_held: Vec<Vec6> = held
        .iter()
        .filter(|u| !map_determines(&r.covariance, u))
        .copied()
        .collect();
    let o = 7 * (k - 1);
    let motion = Mat7::from_fn(|i, j| state.covariance[(o + i, o + j)]);
    // The search left the motion's basin: the motion's answer is of another extrinsic, and
    // the map's stands alone; what it does not determine stays NOT determined.
    let elsewhere = r.search.as_ref().is_some_and(|s| {
        s.adopted
            && (s.moved_deg > lidarcal_refine::snapshot::DISTINCT_DEG
                || s.moved_m > lidarcal_refine::snapshot::DISTINCT_M)
    });
    let before = state.clone();
    let fused = if elsewhere {
        Some(state.replace(k, r))
    } else {
        state.fuse(k, r, &still_held)
    };
    let Some(fused) = fused else {
        let kind = Kind::FuseFailed {
            lidar: name.into(),
            reference: reference.into(),
        };
        diagnostics.push(1, kind);
        return None;
    };
    // Beyond the 99% quantile with fewer than half the keyframes registered, one of the two is
    // of another basin (a repeated motion in a repeated scene: the motion's clock a period
    // off, the keyframes placed there matching the scene's repeat): neither is trusted.
    let beyond = fused.dof > 0 && fused.disagreement > CHI2_99[fused.dof - 1];
    if beyond && 2 * r.used < r.keyframes {
        *state = before;
        let kind = Kind::MapContradicts {
            lidar: name.into(),
            reference: reference.into(),
            disagreement: fused.disagreement,
            dof: fused.dof,
            used: r.used,
            keyframes: r.keyframes,
        };
        diagnostics.push(1, kind);
        let mut out = refinement(r, &fused, Vec::new());
        out.contradicted = true;
        return Some(out);
    }
    if fused.dof > 0 && fused.motion_scale > 1.0 && fused.disagreement > CHI2_99[fused.dof - 1] {
        let kind = Kind::MapDisagrees {
            lidar: name.into(),
            reference: reference.into(),
            disagreement: fused.disagreement,
            dof: fused.dof,
            quantile: CHI2_99[fused.dof - 1],
            scale: fused.motion_scale,
        };
        diagnostics.push(1, kind);
    }
    let recovered = held
        .iter()
        .filter(|u| !still_held.contains(u))
        .map(|u| {
            let u = u.normalize();
            let block = Mat6::from_fn(|r, c| state.covariance[(o + r, o + c)]);
            (u, (u.transpose() * block * u)[(0, 0)].max(0.0).sqrt())
        })
        .collect();
    let mut out = refinement(r, &fused, recovered);
    out.offset_std_s = state.covariance[(o + 6, o + 6)].max(0.0).sqrt();
    out.overlap_share = overlap_share(
        &motion,
        &r.covariance_with_time,
        &r.a_from_b.rotation,
        &still_held,
    );
    Some(out)
}

/// For each of x y z roll pitch yaw (the parent's axes: `parent_from_child` turns the right
/// perturbation's) and the offset, the share of the information the map gives beside the
/// motion's (both covariances before the fusion); -1 along the directions still held.
fn overlap_share(
    motion: &Mat7,
    map: &Mat7,
    parent_from_child: &nalgebra::UnitQuaternion<f64>,
    still_held: &[Vec6],
) -> [f64; 7] {
    let r = parent_from_child.to_rotation_matrix().into_inner();
    let mut turn = Mat7::identity();
    turn.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    turn.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    let var = |c: &Mat7, i: usize| (turn * c * turn.transpose())[(i, i)];
    std::array::from_fn(|i| {
        let along_held = i < 6
            && still_held.iter().any(|u| {
                let u = turn.fixed_view::<6, 6>(0, 0) * u.normalize();
                u[i].abs() > 0.5
            });
        // Information along the axis: 0 where a variance is infinite, infinite where it is 0
        // (a given offset: the motion's alone).
        let (m, o) = (1.0 / var(motion, i).max(0.0), 1.0 / var(map, i).max(0.0));
        if along_held {
            -1.0
        } else if m.is_infinite() || !(m + o > 0.0) {
            0.0
        } else if o.is_infinite() {
            1.0
        } else {
            o / (m + o)
        }
    })
}

/// The map's std along a held direction below which the map determines it, a tenth of the
/// limits the motion is judged by (`handeye.observability`: 0.25 m, 5 deg): a translation's
/// [m] ...
pub(crate) const MAP_DETERMINES_M: f64 = 0.025;
/// ... and a rotation's [rad] (0.5 deg).
pub(crate) const MAP_DETERMINES_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// Whether the map's estimate (covariance `map`, right perturbation) determines the direction
/// `u`: its std along it under [`MAP_DETERMINES_M`] or [`MAP_DETERMINES_RAD`], whichever part
/// of `u` is the larger.
fn map_determines(map: &Mat6, u: &Vec6) -> bool {
    let u = u.normalize();
    let std = (u.transpose() * map * u)[(0, 0)].max(0.0).sqrt();
    let rotation = u.fixed_rows::<3>(3).norm() > u.fixed_rows::<3>(0).norm();
    std.is_finite()
        && std
            < if rotation {
                MAP_DETERMINES_RAD
            } else {
                MAP_DETERMINES_M
            }
}

/// What the refinement `r` and its fusion did.
fn refinement(r: &Refined, fused: &Fused, recovered: Vec<(Vec6, f64)>) -> MapRefinement {
    MapRefinement {
        keyframes: r.keyframes,
        used: r.used,
        outliers: r.outliers,
        correction: fused.correction,
        map_std: Vec6::from_fn(|i, _| r.covariance[(i, i)].max(0.0).sqrt()),
        map_estimate: (
            r.a_from_b,
            r.offset_s,
            r.covariance_with_time[(6, 6)].max(0.0).sqrt(),
        ),
        recovered,
        measurements: r.measurements.clone(),
        offset_std_s: f64::INFINITY,
        overlap_share: [0.0; 7],
        contradicted: false,
        offset_lever_m_per_s: {
            let c = &r.covariance_with_time;
            let w =
                lidarcal_core::Vec3::new(c[(0, 6)], c[(1, 6)], c[(2, 6)]) / c[(6, 6)].max(1e-300);
            r.a_from_b.rotation * w
        },
        disagreement: fused.disagreement,
        directions: fused.dof,
        motion_scale: fused.motion_scale,
    }
}

/// The odometry parameters the map refinement reads two lidars' scans with: the reference's
/// as its odometry ran (fitted to its scene), with the nearer of the two range cuts (a
/// lidar that sees a narrower scene than the reference keeps its near points).
fn refine_odometry(
    reference: &Track,
    other: &Track,
    config: &Config,
) -> lidarcal_odometry::OdometryParams {
    let mut p = reference
        .odometry
        .clone()
        .unwrap_or_else(|| config.odometry.clone());
    if let Some(o) = &other.odometry {
        p.min_range_m = p.min_range_m.min(o.min_range_m);
    }
    p
}

/// The clock the map refinement places b's keyframes with: the pair's model at `offset_s`.
/// A rate the pair estimated places them too (the offset is the one at the rate's reference
/// time); estimated or only tested (then 0), its variance goes into the map's covariance. An
/// estimated jump alike (the offset holds after it).
fn refine_clock(time: &ClockModel, offset_s: f64) -> Clock {
    let mut clock = match &time.rate {
        Some(r) => Clock {
            offset_s,
            rate: if r.finding.estimated() { r.rate } else { 0.0 },
            reference_s: r.reference_s,
            rate_variance: time.rate_variance().unwrap_or(0.0),
            jump: None,
        },
        None => Clock::constant(offset_s),
    };
    clock.jump = time.estimated_jump().map(|j| lidarcal_refine::ClockJump {
        at_s: j.at_s,
        size_s: j.size_s,
        variance_s2: time.jump_variance_s2().unwrap_or(0.0),
    });
    clock
}

/// The scans of a lidar, when it has scans (not a trajectory file or a topic of poses).
fn scans_of(
    lidar: &Lidar<'_>,
) -> Result<Option<Box<dyn lidarcal_odometry::ScanSource>>, PipelineError> {
    match &lidar.source {
        LidarSource::Scans(dir) => Ok(Some(Box::new(crate::source::FolderSource::open(
            dir, None,
        )?))),
        LidarSource::Recording {
            path,
            topic,
            stamps,
        } if lidar.scans => Ok(Some(Box::new(crate::recording::BagScans::open(
            path, topic, *stamps,
        )?))),
        _ => Ok(None),
    }
}
