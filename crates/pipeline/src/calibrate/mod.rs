//! Calibration of a pair of sensors: two tracks (trajectories with optional motion
//! covariances) -> association in time -> motion pairs -> the hand-eye estimate.

mod clock;
pub use clock::JUMP_Z;
pub mod interval;
pub use overlap_only::overlap_only;
mod misfit;
mod overlap_only;
mod rivals;
mod rounds;

use crate::clock::{starting_offset, Anchor, ClockModel, Named, TimeStatus};
use crate::config::Config;
use crate::diagnostics::{Diagnostics, Gap, Kind};
use crate::error::PipelineError;
use lidarcal_core::{FramePair, Mat6, MotionPair, Trajectory};
use lidarcal_handeye::{calibrate, HandEyeSolution, Prior};
use lidarcal_io::covariance::{read_covariances, StampedCovariance};
use lidarcal_io::{read_trajectory, TrajectoryFormat};
use lidarcal_sync::{
    angular_speed_offset, associate, motion_pairs_spanning, AssociationParams, CovarianceTable,
    OffsetEstimate, PairInterval, PairParams,
};
use rounds::{pairs_at, Rounds, RoundsOutcome};
use std::path::{Path, PathBuf};

/// Stamps of a covariance row and of the pose ending its motion agree within this [s]: the
/// rows are written with the poses' own stamps, so only rounding separates them.
const COVARIANCE_STAMP_TOL_S: f64 = 1e-6;

/// A variance factor outside this range means the given covariances do not describe the
/// motions (an odometry's stated covariance is rarely more than 4x off in standard deviation).
const VARIANCE_FACTOR_PLAUSIBLE: (f64, f64) = (0.05, 20.0);

/// The clock-offset check searches this far either side of the configured offset [s].
const OFFSET_SEARCH_S: f64 = 1.0;
/// Offsets below this are not reported [s] (10 ms: a tenth of a 10 Hz scan period).
const OFFSET_NEGLIGIBLE_S: f64 = 0.01;
/// The angular speeds must correlate at least this well at the best lag ...
const OFFSET_MIN_CORRELATION: f64 = 0.5;
/// ... and this much better than at the configured offset.
const OFFSET_MIN_GAIN: f64 = 0.05;

/// One sensor's motion: a trajectory and, if known, the covariance of each motion.
#[derive(Clone, Debug)]
pub struct Track {
    /// Where it came from, for messages (a file, "odometry of lidar_a").
    pub origin: String,
    /// `world_from_sensor` over time.
    pub trajectory: Trajectory,
    /// Covariance of each motion, stamped with the pose that ends it, and where they came
    /// from.
    pub covariances: Option<(String, Vec<StampedCovariance>)>,
    /// The stamps were made up (a KITTI pose file without its times: 10 Hz from t = 0), not
    /// read: such a track pairs only with another of made-up stamps.
    pub assumed_times: bool,
    /// The odometry's parameters when the track is an odometry of scans (fitted to its
    /// scene, see [`crate::odometry::fit_to_scene`]): the map refinement reads the same scans
    /// with its range cut.
    pub odometry: Option<lidarcal_odometry::OdometryParams>,
}

impl Track {
    /// Its trajectory with its origin.
    pub fn named(&self) -> Named<'_> {
        Named {
            trajectory: &self.trajectory,
            origin: &self.origin,
        }
    }
}

/// One sensor's input files.
#[derive(Clone, Debug)]
pub struct TrackFiles {
    /// Trajectory file.
    pub trajectory: PathBuf,
    /// Format, or `None` to detect.
    pub format: Option<TrajectoryFormat>,
    /// KITTI times file.
    pub times: Option<PathBuf>,
    /// Motion covariance file.
    pub covariance: Option<PathBuf>,
}

impl TrackFiles {
    /// Read the files (the reader's fixes go to `diagnostics`).
    pub fn read(&self, diagnostics: &mut Diagnostics) -> Result<Track, PipelineError> {
        // `run.bag:/odom`: a pose topic of a recording.
        if !self.trajectory.exists() {
            if let Some((bag, topic)) =
                crate::recording::split_source(&self.trajectory.to_string_lossy())
            {
                let trajectory = crate::recording::bag_trajectory(
                    &bag,
                    &topic,
                    crate::recording::StampSource::Header,
                    diagnostics,
                )?;
                let covariances = match &self.covariance {
                    None => None,
                    Some(path) => Some((path.display().to_string(), read_covariances(path)?)),
                };
                return Ok(Track {
                    origin: self.trajectory.display().to_string(),
                    trajectory,
                    covariances,
                    assumed_times: false,
                    odometry: None,
                });
            }
        }
        let (trajectory, report) =
            read_trajectory(&self.trajectory, self.format, self.times.as_deref())?;
        diagnostics.extend_reports(report.warnings(&self.trajectory));
        let covariances = match &self.covariance {
            None => None,
            Some(path) => Some((path.display().to_string(), read_covariances(path)?)),
        };
        Ok(Track {
            origin: self.trajectory.display().to_string(),
            trajectory,
            covariances,
            assumed_times: report.synthetic_times,
            odometry: None,
        })
    }
}

/// A track's trajectory and its covariances as a table over its steps.
fn steps_of(
    track: &Track,
    pairs: &PairParams,
    diagnostics: &mut Diagnostics,
) -> Result<Option<CovarianceTable>, PipelineError> {
    let traj = &track.trajectory;
    if traj.len() < 2 {
        return Err(PipelineError::Input(format!(
            "{}: only {} pose(s); at least 2 are needed to form a motion",
            track.origin,
            traj.len()
        )));
    }
    let Some((origin, rows)) = &track.covariances else {
        return Ok(None);
    };
    let rows: Vec<(f64, Mat6)> = rows.iter().map(|r| (r.t_s, r.covariance)).collect();
    let (table, missing) =
        CovarianceTable::from_stamped(traj, &rows, COVARIANCE_STAMP_TOL_S, pairs.step_errors);
    if missing == traj.len() - 1 {
        return Err(PipelineError::Input(format!("{origin}: no row matches a pose stamp of {} (rows must carry the stamp of the pose that ends each motion)", track.origin)));
    }
    if missing > 0 {
        diagnostics.push(
            missing,
            Kind::MissingCovarianceRows {
                origin: origin.clone(),
                motions: traj.len() - 1,
            },
        );
    }
    Ok(Some(table))
}

/// Motion pairs of two tracks: associated in time, spanning at least `pairs.interval_s`
/// (`auto` is resolved by [`calibrate_pair`]; here it means consecutive poses).
pub fn motion_pairs_of(
    a: &Track,
    b: &Track,
    association: &AssociationParams,
    pairs: &PairParams,
    diagnostics: &mut Diagnostics,
) -> Result<Vec<MotionPair>, PipelineError> {
    association.validate()?;
    pairs.validate()?;
    if a.assumed_times != b.assumed_times {
        let (assumed, real) = if a.assumed_times { (a, b) } else { (b, a) };
        return Err(PipelineError::Input(format!("{} has no times (10 Hz from t = 0 was assumed) but {} carries real stamps: the two cannot be put on one clock; give the times file of {} (KITTI's times.txt)", assumed.origin, real.origin, assumed.origin)));
    }
    let cov_a = steps_of(a, pairs, diagnostics)?;
    let cov_b = steps_of(b, pairs, diagnostics)?;
    let (ta, tb) = (&a.trajectory, &b.trajectory);
    let assoc = associate(ta, tb, association).map_err(|source| PipelineError::Sync {
        a: a.origin.clone(),
        b: b.origin.clone(),
        source,
    })?;
    if assoc.unmatched > 0 {
        let gap = match association.matching {
            lidarcal_sync::Matching::Interpolate => Gap::Interpolate {
                max_gap_s: assoc.tolerances.max_gap_s,
            },
            lidarcal_sync::Matching::Nearest => Gap::Nearest {
                max_dt_s: assoc.tolerances.max_dt_s,
            },
        };
        let total = ta.len();
        // A pose or two at the recordings' edges is a matter of course (one of a's falls off
        // b's end when the clock offset moves b's stamps); more is a gap.
        let kind = if assoc.unmatched <= 2 || 100 * assoc.unmatched <= total {
            Kind::EdgePosesSkipped { total, gap }
        } else {
            Kind::PosesUnmatched { total, gap }
        };
        diagnostics.push(assoc.unmatched, kind);
    }
    if assoc.reused > 0 {
        diagnostics.push(assoc.reused, Kind::PosesReused);
    }
    if assoc.interpolated > 0 {
        diagnostics.push(assoc.interpolated, Kind::Interpolated);
    }
    Ok(motion_pairs_spanning(
        &assoc,
        (ta, cov_a.as_ref()),
        (tb, cov_b.as_ref()),
        pairs.interval_s.seconds().unwrap_or(0.0),
    ))
}

/// What the calibration of a pair produced.
#[derive(Clone, Debug)]
pub struct PairCalibration {
    /// The hand-eye solution at the offset found; its covariance is the extrinsic's marginal
    /// one (the offset's uncertainty included).
    pub solution: HandEyeSolution,
    /// b's clock offset.
    pub time: ClockModel,
    /// Motion pairs built (in the last round).
    pub pairs: usize,
    /// Those pairs, at the offset found (b's stamps as the clock model paired them): for
    /// estimates over parts of the recording.
    pub motion_pairs: Vec<MotionPair>,
    /// The span of the pairs, and how it was chosen.
    pub pair_interval: interval::ChosenInterval,
    /// What was skipped or fixed on the way.
    pub diagnostics: Diagnostics,
}

/// Calibrate `a_from_b` (`frames.child` in `frames.parent`) and b's clock offset from the two
/// tracks with `config`'s association, time, pair and hand-eye sections; unobservable
/// directions are held at `prior` when given.
///
/// With `time.estimate` (the default) the offset starts at the angular speeds' best lag and is
/// refined jointly with the extrinsic: each round forms the pairs at the current offset,
/// solves the hand-eye, and takes the joint Gauss-Newton step of the offset, until the step
/// is below `time.tolerance_s`.
pub fn calibrate_pair(
    a: &Track,
    b: &Track,
    frames: &FramePair,
    prior: Option<&Prior>,
    config: &Config,
) -> Result<PairCalibration, PipelineError> {
    config.validate_calibration()?;
    let mut diagnostics = Diagnostics::default();
    let (d, coarse) = if config.time.estimate {
        starting_offset(a.named(), b.named(), config, &mut diagnostics)?
    } else {
        (config.association.time_offset_s, None)
    };
    // Each candidate span (one unless `pairs.interval_s = "auto"`) runs the whole estimate;
    // the most certain wins (see `interval`): judged at the converged offset, since at the
    // coarse one the shortest pairs suffer most from the offset's error.
    interval::check_given(&a.trajectory, config.pairs.interval_s).map_err(PipelineError::Input)?;
    let spans = interval::candidates(&a.trajectory, config.pairs.interval_s);
    let mut tried = Vec::new();
    let mut runs = Vec::new();
    let mut first_error = None;
    for &(t, median) in &spans {
        let c = with_interval(config, t);
        let mut here = Diagnostics::default();
        match run_at(a, b, frames, prior, &c, d, coarse.as_ref(), &mut here) {
            Ok(mut run) => {
                tried.push((t, median, interval::score(&run.solution.covariance)));
                here.append(std::mem::take(&mut run.diagnostics));
                run.diagnostics = here;
                runs.push((c, run));
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    let duration_s = a.trajectory.span_s().map_or(0.0, |(t0, t1)| t1 - t0);
    let Some(best) = interval::best(&tried, duration_s) else {
        return Err(first_error.expect("a span was tried"));
    };
    let pair_interval = if spans.len() == 1 {
        interval::ChosenInterval {
            seconds: spans[0].0,
            reason: spans[0].1.is_finite().then(|| format!("pairs span consecutive poses (median turn {:.1} deg), chosen from the data: they turn by enough already", spans[0].1.to_degrees())),
        }
    } else {
        interval::chosen(&tried, best)
    };
    // One rigid extrinsic must explain the pairs at every span tried, not only at the one
    // chosen: consecutive pairs hide what long ones show (b's poses in millimetres left
    // consecutive pairs' translations merely undetermined, and the 3 s pairs' refused). A
    // span whose estimate holds a direction is not judged so: the held value is a default,
    // and the residual it leaves says nothing of the model (a straight drive's 3 s pairs
    // leave 63% of their translation unexplained with the rotation about the travel held).
    for (i, (_, run)) in runs.iter().enumerate() {
        misfit::check_units(&run.pairs)?;
        if i == best || run.solution.observability.unobservable.is_empty() {
            misfit::check_explained(&run.pairs, &run.solution.a_from_b)?;
        }
    }
    let (resolved, run) = runs.swap_remove(best);
    let config = &resolved;
    diagnostics.append(run.diagnostics);
    let (mut solution, time, pairs) = (run.solution, run.time, run.pairs);
    // With an estimated clock jump or rate the checks pair b's stamps as the estimate did.
    let b_clock = b_as_paired(b, &time);
    let b_paired = b_clock.as_ref().unwrap_or(b);
    misfit::check_long_pairs(
        a,
        b_paired,
        time.offset_s,
        &pairs,
        &solution.a_from_b,
        config,
    )?;
    let increase = time.extrinsic_increase();
    solution.covariance += increase;
    solution.observable_covariance += increase;
    for kind in clock::warnings::clock_warnings(&time) {
        diagnostics.push(1, kind);
    }
    warn_about(&solution, &time, &pairs, a, b, config, &mut diagnostics);
    Ok(PairCalibration {
        solution,
        time,
        pairs: pairs.len(),
        motion_pairs: pairs,
        pair_interval,
        diagnostics,
    })
}

/// `config` with the pairs spanning `seconds`.
fn with_interval(config: &Config, seconds: f64) -> Config {
    Config {
        pairs: PairParams {
            interval_s: PairInterval::Seconds(seconds),
            ..config.pairs.clone()
        },
        ..config.clone()
    }
}

/// The estimate with `config`'s pair span from the starting offset `d`: the rounds (among
/// rival peaks when the coarse search found them), or one solve at a given offset.
#[allow(clippy::too_many_arguments)]
fn run_at(
    a: &Track,
    b: &Track,
    frames: &FramePair,
    prior: Option<&Prior>,
    config: &Config,
    d: f64,
    coarse: Option<&OffsetEstimate>,
    diagnostics: &mut Diagnostics,
) -> Result<RoundsOutcome, PipelineError> {
    if !config.time.estimate {
        let mut here = Diagnostics::default();
        let pairs = pairs_at(a, b, d, config, &mut here)?;
        let solution = calibrate(&pairs, frames, prior, &config.handeye)?;
        return Ok(RoundsOutcome {
            solution,
            time: ClockModel::given(d),
            pairs,
            diagnostics: here,
        });
    }
    let ctx = Rounds {
        a,
        b,
        frames,
        prior,
        config,
        coarse,
        excluded: None,
    };
    let outcome = match coarse.filter(|c| has_rivals(c, config)) {
        Some(c) => rivals::choose_among_peaks(&ctx, c, diagnostics),
        None => ctx.run(d, &Anchor::of_coarse(coarse, config)),
    }?;
    clock::decide(&ctx, outcome)
}

/// b's track on a's clock as the estimate paired it, when its clock was modelled beyond one
/// offset: an estimated jump undone, then an estimated rate.
fn b_as_paired(b: &Track, time: &ClockModel) -> Option<Track> {
    let after_jump = time
        .estimated_jump()
        .map(|j| clock::terms::jumped(b, j, time.offset_s, true));
    match time.estimated_rate() {
        Some(r) => Some(clock::terms::rescaled(
            after_jump.as_ref().unwrap_or(b),
            r.rate,
            time.offset_s,
            r.reference_s,
        )),
        None => after_jump,
    }
}

/// Whether the coarse search found other peaks that correlate nearly as well (a repeating
/// motion): then the hand-eye fit decides among them.
fn has_rivals(c: &OffsetEstimate, config: &Config) -> bool {
    c.correlation >= config.time.min_correlation && c.rivals.iter().any(|r| r.0.is_finite())
}

/// The scale of the given covariances that the residuals estimate, when it is implausible
/// (outside [`VARIANCE_FACTOR_PLAUSIBLE`]); `None` when plausible or when no covariances
/// were given. With drift covariances given too (the odometry's map-anchored errors over a
/// pair), the per-motion and the drift parts share the residuals, and the fit may give all
/// of them to one: a per-motion factor of zero beside a drift factor of 0.6 is the data
/// choosing between the two parts of plausible files, not files that do not describe the
/// motions (it said "0.000x" on 3 of 24 simulated runs of the demo's rig). Such files are
/// implausible only when neither part is in range.
fn implausible_scale(
    noise: &lidarcal_handeye::noise::NoiseModel,
    drift_given: bool,
) -> Option<f64> {
    let lidarcal_handeye::noise::NoiseModel::Given {
        variance_factor,
        drift_factor,
        ..
    } = *noise
    else {
        return None;
    };
    let scale = if drift_given {
        variance_factor.max(drift_factor)
    } else {
        variance_factor
    };
    (!(VARIANCE_FACTOR_PLAUSIBLE.0..=VARIANCE_FACTOR_PLAUSIBLE.1).contains(&scale)).then_some(scale)
}

/// The warnings a finished pair calibration earns.
fn warn_about(
    solution: &HandEyeSolution,
    time: &ClockModel,
    pairs: &[MotionPair],
    a: &Track,
    b: &Track,
    config: &Config,
    diagnostics: &mut Diagnostics,
) {
    if pairs.iter().any(|p| p.a_covariance.is_some())
        && matches!(
            solution.noise,
            lidarcal_handeye::noise::NoiseModel::Isotropic { .. }
        )
    {
        diagnostics.push(1, Kind::CovariancesIncomplete);
    }
    let drift_given = pairs
        .iter()
        .any(|p| p.a_drift_covariance.is_some() || p.b_drift_covariance.is_some());
    if let Some(scale) = implausible_scale(&solution.noise, drift_given) {
        let range = VARIANCE_FACTOR_PLAUSIBLE;
        diagnostics.push(1, Kind::ImplausibleScale { scale, range });
    }
    if let Some(split) = solution.split.as_ref().filter(|s| s.disagree()) {
        let d = &split.difference;
        let rot = d.fixed_rows::<3>(3).norm().to_degrees();
        let trans = d.fixed_rows::<3>(0).norm() * 100.0;
        diagnostics.push(
            1,
            Kind::HalvesDisagree {
                split_s: split.split_s,
                rot_deg: rot,
                trans_cm: trans,
                sigmas: (split.mahalanobis_sq / split.threshold).sqrt(),
                mahalanobis_sq: split.mahalanobis_sq,
                threshold: split.threshold,
            },
        );
    }
    if matches!(time.status, TimeStatus::Given) {
        warn_if_offset_unmodelled(a, b, config, diagnostics);
    }
    if let TimeStatus::Estimated {
        rounds,
        converged: false,
    } = time.status
    {
        let offset_s = time.offset_s;
        diagnostics.push(1, Kind::OffsetStillMoving { rounds, offset_s });
    }
    if !solution.converged {
        let max_iterations = config.handeye.lm.max_iterations;
        diagnostics.push(1, Kind::HandEyeIterationLimit { max_iterations });
    }
}

/// With the offset given rather than estimated: warn when the angular speeds say it is off.
fn warn_if_offset_unmodelled(a: &Track, b: &Track, config: &Config, diagnostics: &mut Diagnostics) {
    if let Some(e) = angular_speed_offset(
        &a.trajectory,
        &b.trajectory,
        config.association.time_offset_s,
        OFFSET_SEARCH_S,
    ) {
        let off = e.offset_s - config.association.time_offset_s;
        if off.abs() > OFFSET_NEGLIGIBLE_S.max(0.25 * e.step_s)
            && e.correlation >= OFFSET_MIN_CORRELATION
            && e.correlation > e.correlation_at_assumed + OFFSET_MIN_GAIN
        {
            let kind = Kind::OffsetUnmodelled {
                off_s: off,
                correlation: e.correlation,
                at_assumed: e.correlation_at_assumed,
                best_s: e.offset_s,
            };
            diagnostics.push(1, kind);
        }
    }
}

/// A prior from a `result.json` (or any JSON with at least `translation_m` and
/// `rotation_xyzw`): its pose, and its covariance when given and positive definite.
pub fn read_prior(path: &Path) -> Result<Prior, PipelineError> {
    let p = lidarcal_io::result_json::read_pose_prior(path)?;
    Ok(Prior {
        a_from_b: p.parent_from_child,
        covariance: p.covariance.filter(|c| c.cholesky().is_some()),
    })
}

#[cfg(test)]
mod tests {
    use super::implausible_scale;
    use lidarcal_handeye::noise::NoiseModel;

    fn given(variance_factor: f64, drift_factor: f64) -> NoiseModel {
        NoiseModel::Given {
            variance_factor,
            drift_factor,
            extra_rot_std_rad: 0.0,
            extra_trans_std_m: 0.0,
        }
    }

    #[test]
    fn a_fit_that_gives_the_residuals_to_the_drift_is_not_implausible_files() {
        // Measured on the simulated hall: the per-motion factor at its floor, the drift's 0.57.
        assert_eq!(implausible_scale(&given(1e-12, 0.57), true), None);
        assert_eq!(implausible_scale(&given(1.0, 0.0), true), None);
        assert_eq!(implausible_scale(&given(1.0, 0.0), false), None);
        // Without drift covariances a vanishing factor is what it says.
        assert_eq!(implausible_scale(&given(1e-12, 0.0), false), Some(1e-12));
        // Files in other units: both parts far off.
        assert_eq!(
            implausible_scale(&given(3283.0, 3283.0), true),
            Some(3283.0)
        );
        assert_eq!(implausible_scale(&given(1e-4, 1e-4), true), Some(1e-4));
        // No covariances given: nothing to judge.
        let iso = NoiseModel::Isotropic {
            rot_std_rad: 0.01,
            trans_std_m: 0.01,
        };
        assert_eq!(implausible_scale(&iso, true), None);
    }
}
