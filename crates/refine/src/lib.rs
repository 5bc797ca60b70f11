//! Map-based refinement of an extrinsic, after the hand-eye calibration.
//!
//! Hand-eye calibration sees the lidars only through their motions, and an odometry's
//! systematic errors reach the extrinsic: a motion error that grows with the rotation acts
//! like a lever arm and moves the translation by millimetres to a centimetre (measured on the
//! simulated tunnel's occluded lidar: 1.3 cm with the other lidar's true motion, with a stated
//! std of 2 mm); and planar motion cannot determine the height at all. Here the extrinsic is
//! measured directly instead: at keyframes along the recording the other lidar's scan, deskewed
//! with its trajectory, is registered (VGICP) into the reference lidar's local map, built from
//! the reference's scans within a window of that instant and those chosen by place (`place`),
//! at the reference's odometry poses; each keyframe gives
//! `a_from_b = world_from_a(t - d)^-1 world_from_b` with the match's covariance, and the
//! keyframes are combined ([`combine`]) into one estimate whose covariance comes from
//! their scatter. The keyframes are placed with the hand-eye's clock offset `d`, and measure it
//! as well: an error of `d` moves each keyframe along the reference's velocity there (0.3 ms:
//! 0.3 mm at 1 m/s, and 0.003 deg at 10 deg/s), so where the motion turns one way and then the
//! other the keyframes determine it, better than the motion pairs do when the rotation rate
//! varies little (a wheeled rig weaving through a hall: std 4-5 ms from the motion, about 0.3
//! ms from the map).
//!
//! It needs both lidars' scans and the lidars to see common surfaces within the window (the
//! keyframes whose match fails are counted); it reads each keyframe's scan and the reference's
//! scans around it, a few per keyframe, and never prints.

mod combine;
mod keyframe;
pub mod params;
mod place;
mod search;
pub mod snapshot;

pub use combine::{Mat7, Vec7};
pub use keyframe::{Scans, VelocitySpan};
pub use params::RefineParams;
pub use search::Basin;
pub use snapshot::{register_snapshot, search_snapshot, Searched, Snapshot};

use keyframe::{keyframe, Outcome};
use lidarcal_core::{Mat6, Pose, Trajectory, Vec6};
use lidarcal_odometry::{Odometry, OdometryParams};
use rayon::prelude::*;

/// What the refinement gave.
#[derive(Clone, Debug)]
pub struct Refined {
    /// The refined `a_from_b`.
    pub a_from_b: Pose,
    /// Its covariance (x y z rx ry rz, right perturbation).
    pub covariance: Mat6,
    /// The clock offset the keyframes determine [s] (at the given [`Clock`]'s reference time;
    /// with a constant clock, the other's stamp `t` was taken at `t - offset_s` on the
    /// reference's clock): the given offset moved by where the
    /// keyframes' pattern along the reference's velocity puts it (see [`combine`]); where the
    /// velocity hardly varies, the given offset with a large variance.
    pub offset_s: f64,
    /// Covariance of the extrinsic and the offset (x y z rx ry rz dt); its top-left block is
    /// [`Refined::covariance`].
    pub covariance_with_time: Mat7,
    /// Keyframes tried.
    pub keyframes: usize,
    /// Keyframes that registered and entered the estimate.
    pub used: usize,
    /// Keyframes whose scan did not register to the reference's map.
    pub no_match: usize,
    /// Keyframes outside the trajectories' common span.
    pub uncovered: usize,
    /// Keyframes down-weighted as outliers.
    pub outliers: usize,
    /// Scans that could not be read, and the first reader's message.
    pub unreadable: (usize, Option<String>),
    /// How many times the keyframes were placed: more than once where their fit moved the
    /// clock offset beyond its uncertainty (see [`refine`]).
    pub clock_rounds: usize,
    /// The global search, where it ran (see [`wants_search`]).
    pub search: Option<GlobalSearch>,
    /// What each keyframe in the estimate measured, in time order: for estimates over parts
    /// of the recording (the mount over time).
    pub measurements: Vec<KeyframeMeasurement>,
}

/// One keyframe's measurement of the extrinsic.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyframeMeasurement {
    /// When, on the reference's clock [s].
    pub t_s: f64,
    /// The extrinsic it measured.
    pub a_from_b: Pose,
    /// Its match's covariance (x y z rx ry rz, right perturbation).
    pub covariance: Mat6,
    /// The reference's body velocity there (x y z rx ry rz, per second).
    pub velocity: Vec6,
    /// The clock offset it was placed with [s]: placed at `offset_s + e` instead, it would
    /// have measured `a_from_b Exp(e j)`, `j` its [`KeyframeMeasurement::offset_column`].
    pub offset_s: f64,
    /// Its group: keyframes of one group share the reference's scans.
    pub group: usize,
}

impl KeyframeMeasurement {
    /// How the measurement moves (right perturbation) per second of offset error, about the
    /// extrinsic `centre`: `-Ad(centre^-1) v` (see [`combine`]).
    pub fn offset_column(&self, centre: &Pose) -> Vec6 {
        combine::offset_column(centre, &self.velocity)
    }
}

/// What the global search found, and whether the keyframes started from it.
#[derive(Clone, Debug, PartialEq)]
pub struct GlobalSearch {
    /// The basin the searched keyframes agreed on most.
    pub basin: search::Basin,
    /// Whether the keyframes started from it (at least two searched keyframes agreed on it,
    /// and at least as many keyframes registered from it as from the motion's answer).
    pub adopted: bool,
    /// How far it lies from the motion's answer [deg] ...
    pub moved_deg: f64,
    /// ... [m].
    pub moved_m: f64,
    /// Keyframes registered from the motion's answer, and from the basin.
    pub registered: (usize, usize),
}

/// Whether the keyframes' start must come from a global search rather than the motion's
/// answer: the motion held a rotation (the answer about it is the noise's), or fewer than half
/// the keyframes registered from it.
pub fn wants_search(held: &[Vec6], registered: usize, tried: usize) -> bool {
    let holds_rotation = held
        .iter()
        .any(|u| u.fixed_rows::<3>(3).norm() > u.fixed_rows::<3>(0).norm());
    holds_rotation || 2 * registered < tried
}

/// The other lidar's clock against the reference's: its stamp `t` was taken at
/// `t - offset_s - rate (t - offset_s - reference_s)` on the reference's clock, so that
/// `offset_s` is the offset at `reference_s` (the reference's clock) and the offset moves by
/// `rate` seconds per second. A constant offset has `rate` 0. With a `jump`, the stamps
/// before it carry `offset_s - jump.size_s` instead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clock {
    /// The offset at `reference_s` [s].
    pub offset_s: f64,
    /// How fast the other's clock gains on the reference's [s/s].
    pub rate: f64,
    /// The time the offset is stated at, on the reference's clock [s].
    pub reference_s: f64,
    /// The rate's variance [(s/s)^2]: a rate the motion tested and found alike (rate 0)
    /// is still uncertain by its test's std. The keyframes are placed with `rate`; a rate
    /// error moves each by its time from `reference_s`, and the refined estimate's covariance
    /// carries what that does to it (see `combine`). 0: the rate is taken as exact.
    pub rate_variance: f64,
    /// A jump of the other's clock during the recording (the rate's line holds after it).
    pub jump: Option<ClockJump>,
}

/// A jump of the other lidar's clock: its stamps before `at_s` (the reference's clock) carry
/// the offset less `size_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockJump {
    /// When, on the reference's clock [s].
    pub at_s: f64,
    /// How far the other's clock jumped ahead [s].
    pub size_s: f64,
    /// Its variance [s^2]: a keyframe before the jump is misplaced by its error, and the
    /// refined estimate's covariance carries what that does to it (see `combine`).
    pub variance_s2: f64,
}

impl Clock {
    /// One offset for the whole recording.
    pub fn constant(offset_s: f64) -> Self {
        Self {
            offset_s,
            rate: 0.0,
            reference_s: 0.0,
            rate_variance: 0.0,
            jump: None,
        }
    }

    /// The reference's time of the other's stamp `t_s`.
    pub fn reference_time(&self, t_s: f64) -> f64 {
        let mut t = t_s - self.offset_s;
        if let Some(j) = self.jump.filter(|j| t + j.size_s < j.at_s) {
            t += j.size_s;
        }
        t - self.rate * (t - self.reference_s)
    }

    /// The clock's uncertain parameters beyond the offset, as the keyframes feel them.
    fn nuisances(&self) -> Vec<combine::Nuisance> {
        let mut out = Vec::new();
        if self.rate_variance > 0.0 {
            out.push(combine::Nuisance::Rate {
                t_ref_s: self.reference_s,
                variance: self.rate_variance,
            });
        }
        if let Some(j) = self.jump.filter(|j| j.variance_s2 > 0.0) {
            out.push(combine::Nuisance::Jump {
                at_s: j.at_s,
                variance: j.variance_s2,
            });
        }
        out
    }
}

/// Why there is no refined estimate.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// Too few keyframes registered.
    #[error("only {used} of {tried} keyframes registered to the reference's map (need {need}: {no_match} did not match, {uncovered} fell outside the trajectories): the lidars may not see common surfaces within refine.window_s = {window_s} s")]
    TooFewKeyframes {
        /// Keyframes that registered.
        used: usize,
        /// Keyframes tried.
        tried: usize,
        /// Fewest needed.
        need: usize,
        /// That did not match.
        no_match: usize,
        /// Outside the trajectories.
        uncovered: usize,
        /// The window.
        window_s: f64,
    },
}

/// Keyframe scans of `other`: one per `interval` of its stamps, at most `max` (evenly spread).
fn keyframes(stamps: &[f64], interval: f64, max: usize) -> Vec<usize> {
    let mut picks = Vec::new();
    let mut next = f64::NEG_INFINITY;
    for (k, s) in stamps.iter().enumerate() {
        if *s >= next {
            picks.push(k);
            next = s + interval;
        }
    }
    if picks.len() > max {
        let n = picks.len();
        picks = (0..max).map(|i| picks[i * n / max]).collect();
    }
    picks
}

/// Keyframes that fit the recording: one per `params.keyframe_interval_s`, or, where that
/// gives fewer than [`DENSE_TARGET`] times the minimum (a recording of a few seconds), denser,
/// down to every scan. Each keyframe's group ([`group_of`]) with it.
fn fitted_keyframes(stamps: &[f64], params: &RefineParams) -> (Vec<usize>, Vec<usize>) {
    let mut picks = keyframes(stamps, params.keyframe_interval_s, params.max_keyframes);
    let target = DENSE_TARGET * params.min_keyframes;
    if picks.len() < target && stamps.len() > picks.len() {
        let span = stamps.last().copied().unwrap_or(0.0) - stamps.first().copied().unwrap_or(0.0);
        let interval = (span / target as f64).min(params.keyframe_interval_s);
        picks = keyframes(stamps, interval, params.max_keyframes);
    }
    let t0 = picks.first().map_or(0.0, |&k| stamps[k]);
    let groups = picks
        .iter()
        .map(|&k| group_of(stamps[k] - t0, params.keyframe_interval_s))
        .collect();
    (picks, groups)
}

/// Fewest independent groups of keyframes (see [`group_of`]) for a refined estimate: their
/// scatter is the covariance.
const MIN_GROUPS: usize = 4;

/// A short recording's keyframes are taken at this many times the minimum.
const DENSE_TARGET: usize = 3;

/// Keyframes closer than the default spacing share the reference's scans (their local maps
/// overlap) and are not independent: their scores are summed by group (one per
/// `keyframe_interval_s`) before their scatter is taken (see [`combine`]).
fn group_of(since_first_s: f64, interval_s: f64) -> usize {
    (since_first_s / interval_s + 1e-9).floor().max(0.0) as usize
}

/// `odometry`'s range filter and deskewing, at the refinement's voxels and neighbourhoods.
pub(crate) fn at_refinement_voxels(
    odometry: &OdometryParams,
    params: &RefineParams,
) -> OdometryParams {
    OdometryParams {
        scan_voxel_m: params.scan_voxel_m,
        map_voxel_m: params.map_voxel_m,
        covariance_cell_m: params.covariance_cell_m,
        ..odometry.clone()
    }
}

/// Scan `k` of `scans` read and deskewed, its points thinned at `odometry.scan_voxel_m`
/// (sensor frame, at the instant returned, on the scan's own clock): what `evaluate` places
/// in its windows. With `by_reference` (the reference's trajectory, `reference_from_lidar` and
/// the clock) the motion is the reference's carried through the extrinsic, as a keyframe's
/// is, so that the scan rests on the trajectory that places it; without, its own
/// trajectory's; `span` picks the poses that give that motion's velocity. `Ok(None)` where
/// the trajectory does not cover the scan; `Err` with the reader's message.
pub fn deskewed_scan(
    scans: &Scans,
    k: usize,
    odometry: &OdometryParams,
    by_reference: Option<(&Trajectory, &Pose, Clock)>,
    span: VelocitySpan,
) -> Result<Option<(Vec<lidarcal_core::Vec3>, f64)>, String> {
    let sweep = match by_reference {
        Some((reference, a_from_b, clock)) => {
            keyframe::sweep_by_reference((reference, scans), k, (a_from_b, clock), odometry, span)?
        }
        None => keyframe::sweep(scans, k, odometry, span)?,
    };
    Ok(sweep.map(|s| match s {
        keyframe::Sweep::Untimed(cloud, t_s) => (Odometry::thinned(odometry, &cloud.points), t_s),
        keyframe::Sweep::Timed(timed, t_s, motion) => {
            (Odometry::deskewed_points(&timed, &motion), t_s)
        }
    }))
}

/// At most this many placements of the keyframes (see [`refine`]).
const MAX_CLOCK_ROUNDS: usize = 8;
/// The keyframes are placed again only where their fit moves the offset by more than this
/// [s] and more than 3 of its stds (half a std: more rounds, no better on a straight drive,
/// and three times the time).
const REPLACE_OFFSET_S: f64 = 0.005;

/// The keyframes of one refinement and what they need to be measured.
struct Keyed<'a> {
    reference: &'a Scans<'a>,
    reference_stamps: &'a [f64],
    other: &'a Scans<'a>,
    picks: &'a [usize],
    groups: &'a [usize],
    odometry: &'a OdometryParams,
    params: &'a RefineParams,
    parallel: bool,
}

impl Keyed<'_> {
    /// Every keyframe measured from `a_from_b` at `clock`; the counts of those that gave
    /// nothing into `out` (reset first).
    fn measure(
        &self,
        a_from_b: &Pose,
        held: &[Vec6],
        clock: Clock,
        out: &mut Refined,
    ) -> Vec<combine::Measured> {
        let one = |k: &usize| {
            keyframe(
                self.reference,
                self.reference_stamps,
                self.other,
                *k,
                (a_from_b, held),
                clock,
                self.odometry,
                self.params,
            )
        };
        // Keyframes are independent: side by side where the sources read any scan cheaply (a
        // recording is read as a stream, so in order), collected in order either way.
        let outcomes: Vec<Outcome> = if self.parallel {
            self.picks.par_iter().map(one).collect()
        } else {
            self.picks.iter().map(one).collect()
        };
        (out.uncovered, out.no_match, out.unreadable) = (0, 0, (0, None));
        let mut measured = Vec::new();
        for (outcome, &group) in outcomes.into_iter().zip(self.groups) {
            match outcome {
                Outcome::Fit(fit) => measured.push(combine::Measured {
                    a_from_b: fit.0,
                    covariance: fit.1,
                    velocity: fit.2,
                    t_s: fit.3,
                    group,
                }),
                Outcome::Uncovered => out.uncovered += 1,
                Outcome::NoMatch => out.no_match += 1,
                Outcome::Unreadable(e) => {
                    out.unreadable.0 += 1;
                    out.unreadable.1.get_or_insert(e);
                }
            }
        }
        measured
    }
}

/// Refine `a_from_b` (the other lidar in the reference's frame; its stamps on the reference's
/// clock by `clock`) against the reference's maps; the
/// keyframes run on the rayon pool when `parallel` (the result is the same). `held`: the
/// directions of `a_from_b` (right perturbation) the motion could not determine; each keyframe
/// searches the translations among them before registering (see `keyframe::search_held`).
/// Where the motion held a rotation or fewer than half the keyframes register from `a_from_b`,
/// the start comes from a search over every orientation instead ([`wants_search`],
/// [`Refined::search`]); where the keyframes' fit moves the clock offset beyond its
/// uncertainty, they are placed again at the moved offset ([`Refined::clock_rounds`]).
pub fn refine(
    reference: &Scans,
    other: &Scans,
    (a_from_b, clock, held): (&Pose, Clock, &[Vec6]),
    odometry: &OdometryParams,
    params: &RefineParams,
    parallel: bool,
) -> Result<Refined, RefineError> {
    let reference_stamps: Vec<f64> = (0..reference.source.len())
        .map(|k| reference.source.stamp_s(k))
        .collect();
    let other_stamps: Vec<f64> = (0..other.source.len())
        .map(|k| other.source.stamp_s(k))
        .collect();
    let odometry = &at_refinement_voxels(odometry, params);
    let (picks, groups) = fitted_keyframes(&other_stamps, params);
    let mut out = Refined {
        a_from_b: *a_from_b,
        covariance: Mat6::zeros(),
        offset_s: clock.offset_s,
        covariance_with_time: Mat7::zeros(),
        keyframes: picks.len(),
        used: 0,
        no_match: 0,
        uncovered: 0,
        outliers: 0,
        unreadable: (0, None),
        clock_rounds: 0,
        search: None,
        measurements: Vec::new(),
    };
    let keyed = Keyed {
        reference,
        reference_stamps: &reference_stamps,
        other,
        picks: &picks,
        groups: &groups,
        odometry,
        params,
        parallel,
    };
    // The keyframes are placed with the clock; where their fit moves the offset beyond its
    // own uncertainty (a motion that could not tell the offset, half a second off on a
    // straight drive), they are placed again at the moved offset and measured again.
    let (mut start, mut clock) = (*a_from_b, clock);
    let (measured, combined) = loop {
        out.clock_rounds += 1;
        let mut measured = keyed.measure(&start, held, clock, &mut out);
        if out.clock_rounds == 1 && wants_search(held, measured.len(), picks.len()) {
            let found = search::search_start(
                (reference, &reference_stamps),
                other,
                &picks,
                (&start, clock),
                (odometry, params),
            );
            if let Some(basin) = found {
                let mut trial = out.clone();
                let from_basin = keyed.measure(&basin.a_from_b, held, clock, &mut trial);
                let adopted = basin.agree >= 2 && from_basin.len() >= measured.len();
                let moved = start.inverse() * basin.a_from_b;
                out.search = Some(GlobalSearch {
                    adopted,
                    moved_deg: moved.rotation.angle().to_degrees(),
                    moved_m: moved.translation.vector.norm(),
                    basin,
                    registered: (measured.len(), from_basin.len()),
                });
                if adopted {
                    start = out.search.as_ref().map_or(start, |s| s.basin.a_from_b);
                    measured = from_basin;
                    (out.uncovered, out.no_match, out.unreadable) =
                        (trial.uncovered, trial.no_match, trial.unreadable);
                }
            }
        }
        let too_few = |used: usize| RefineError::TooFewKeyframes {
            used,
            tried: out.keyframes,
            need: params.min_keyframes,
            no_match: out.no_match,
            uncovered: out.uncovered,
            window_s: params.window_s,
        };
        let distinct_groups = {
            let mut g: Vec<usize> = measured.iter().map(|m| m.group).collect();
            g.dedup();
            g.len()
        };
        if measured.len() < params.min_keyframes || distinct_groups < MIN_GROUPS {
            return Err(too_few(measured.len()));
        }
        let combined = combine::combine(&start, &measured, &clock.nuisances())
            .ok_or_else(|| too_few(measured.len()))?;
        let moved = combined.offset_correction_s;
        let std = combined.covariance[(6, 6)].max(0.0).sqrt();
        if !params.estimate_offset
            || out.clock_rounds >= MAX_CLOCK_ROUNDS
            || moved.abs() <= (3.0 * std).max(REPLACE_OFFSET_S)
        {
            break (measured, combined);
        }
        start = combined.a_from_b;
        clock.offset_s += moved;
    };
    out.used = measured.len();
    out.a_from_b = combined.a_from_b;
    let (t2, r2) = (
        params.systematic_translation_m.powi(2),
        params.systematic_rotation_deg.to_radians().powi(2),
    );
    let mut covariance = combined.covariance;
    if params.systematic_correlation > 0.0 {
        // Equicorrelated keyframes (see `RefineParams::systematic_correlation`): what does
        // not average away has a single match's shape.
        let mean = measured.iter().map(|m| m.covariance).sum::<Mat6>() / measured.len() as f64;
        let shared = (mean + mean.transpose()) * (0.5 * params.systematic_correlation);
        let mut block = covariance.fixed_view_mut::<6, 6>(0, 0);
        block += shared;
    }
    for (i, floor) in [
        t2,
        t2,
        t2,
        r2,
        r2,
        r2,
        params.systematic_offset_ms.powi(2) * 1e-6,
    ]
    .into_iter()
    .enumerate()
    {
        covariance[(i, i)] += floor;
    }
    out.covariance = covariance.fixed_view::<6, 6>(0, 0).into_owned();
    out.covariance_with_time = covariance;
    out.offset_s = clock.offset_s + combined.offset_correction_s;
    out.outliers = combined.outliers;
    out.measurements = measured
        .iter()
        .map(|m| KeyframeMeasurement {
            t_s: m.t_s,
            a_from_b: m.a_from_b,
            covariance: m.covariance,
            velocity: m.velocity,
            offset_s: clock.offset_s,
            group: m.group,
        })
        .collect();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clock that gains `r` s/s: b stamps `t + d + r (t - t_ref)` at the reference's time
    /// `t`; the clock maps it back, to first order in `r` (the rest, `r^2 (t - t_ref)`, is 2 us
    /// at 200 ppm, 50 s from the reference).
    #[test]
    fn a_drifting_clock_maps_stamps_back_to_the_reference() {
        let clock = Clock {
            offset_s: 0.037,
            rate: 200e-6,
            reference_s: 50.0,
            rate_variance: 0.0,
            jump: None,
        };
        for t in [0.0, 50.0, 100.0] {
            let stamp = t + 0.037 + 200e-6 * (t - 50.0);
            assert!((clock.reference_time(stamp) - t).abs() < 3e-6, "{t}");
        }
        assert_eq!(Clock::constant(0.5).reference_time(10.0), 9.5);
    }

    /// A clock that jumped 20 ms ahead at 40 s: stamps before it carry the smaller offset.
    #[test]
    fn a_jumped_clock_maps_stamps_on_either_side_back_to_the_reference() {
        let clock = Clock {
            jump: Some(ClockJump {
                at_s: 40.0,
                size_s: 0.02,
                variance_s2: 0.0,
            }),
            ..Clock::constant(0.05)
        };
        for t in [0.0, 39.95, 40.05, 100.0] {
            let d = if t < 40.0 { 0.03 } else { 0.05 };
            assert!((clock.reference_time(t + d) - t).abs() < 1e-12, "{t}");
        }
    }

    #[test]
    fn keyframes_are_spread_over_the_stamps() {
        let stamps: Vec<f64> = (0..100).map(|k| k as f64 * 0.1).collect();
        assert_eq!(
            keyframes(&stamps, 1.0, 100),
            (0..10).map(|k| 10 * k).collect::<Vec<_>>()
        );
        assert_eq!(keyframes(&stamps, 1.0, 5), vec![0, 20, 40, 60, 80]);
    }
}
