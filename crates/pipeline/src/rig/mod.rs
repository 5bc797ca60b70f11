//! `calibrate`: raw recordings of a rig of lidars to every lidar's extrinsic and clock offset
//! against the reference. The stage reads as its algorithm:
//!
//! 1. each lidar's motion: its odometry over its scans, or its trajectory ([`motion`]);
//! 2. every lidar against the reference, and with three or more every other pair: time
//!    alignment and hand-eye ([`pairs`], [`crate::calibrate::calibrate_pair`]); which lidar's
//!    clock jumped ([`clock`]);
//! 3. with three or more lidars, one joint estimate that makes the rig cycle-consistent
//!    ([`joint`]);
//! 4. the map refinement of every lidar whose scans and the reference's are at hand
//!    ([`refine`], [`map_refine`]);
//! 5. each lidar's result in the `result.json` schema ([`results`]).

mod clock;
mod inputs;
pub mod joint;
mod map_refine;
mod motion;
mod pairs;
mod priors;
mod refine;
mod results;
pub mod window;

use crate::calibrate::{PairCalibration, Track, TrackFiles};
use crate::config::Config;
use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use crate::progress::Progress;
use crate::recording::StampSource;
use joint::JointEstimate;
use lidarcal_core::CalibrationResult;
pub use refine::MapRefinement;
use std::path::PathBuf;
use std::time::Instant;
pub use window::{WindowParams, Windows};

/// Where a lidar's motion comes from.
#[derive(Clone, Debug)]
pub enum LidarSource {
    /// A folder of scans (the odometry runs over it).
    Scans(PathBuf),
    /// A trajectory file with, optionally, its motion covariances.
    Trajectory(TrackFiles),
    /// A topic of a recording (ROS1 bag, MCAP, db3, ROS2 bag folder): point clouds (the
    /// odometry runs over them) or poses (a trajectory).
    Recording {
        /// The recording.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Which stamps.
        stamps: StampSource,
    },
}

impl LidarSource {
    /// The files and folders it reads (no output may be one of them).
    pub fn paths(&self) -> Vec<PathBuf> {
        match self {
            LidarSource::Scans(dir) => vec![dir.clone()],
            LidarSource::Trajectory(t) => {
                [Some(&t.trajectory), t.times.as_ref(), t.covariance.as_ref()]
                    .into_iter()
                    .flatten()
                    .cloned()
                    .collect()
            }
            LidarSource::Recording { path, .. } => vec![path.clone()],
        }
    }

    /// Whether the odometry runs over it: a folder of scans, or a recording's topic of point
    /// clouds (the recording is opened to read the topic's type; a recording that does not
    /// open, or lacks the topic, is an error).
    pub fn reads_scans(&self) -> Result<bool, PipelineError> {
        match self {
            LidarSource::Scans(_) => Ok(true),
            LidarSource::Trajectory(_) => Ok(false),
            LidarSource::Recording { path, topic, .. } => {
                let bag = lidarcal_bag::Bag::open(path)?;
                let t = bag.require_topic(topic)?;
                Ok(lidarcal_bag::info::usable_as(&t.msg_type)
                    .is_some_and(|u| u.starts_with("scans")))
            }
        }
    }
}

/// One lidar of the rig.
#[derive(Clone, Debug)]
pub struct LidarInput {
    /// Its frame name (unique in the rig).
    pub name: String,
    /// Its recording.
    pub source: LidarSource,
}

/// The calibration of one pair of lidars.
#[derive(Clone, Debug)]
pub struct PairOutcome {
    /// Parent (index into [`RigCalibration::names`]).
    pub i: usize,
    /// Child.
    pub j: usize,
    /// What the pair gave.
    pub calibration: PairCalibration,
}

/// What `calibrate` produced.
#[derive(Clone, Debug)]
pub struct RigCalibration {
    /// Lidar names, the reference first.
    pub names: Vec<String>,
    /// Each lidar as given (same order).
    pub inputs: Vec<LidarInput>,
    /// Each lidar's motion (same order).
    pub tracks: Vec<Track>,
    /// Pairwise calibrations: every lidar against the reference, then (three or more lidars)
    /// every other pair.
    pub pairwise: Vec<PairOutcome>,
    /// The joint estimate (three or more lidars).
    pub joint: Option<JointEstimate>,
    /// The result of every lidar but the reference, in the `result.json` schema (the joint
    /// estimate's pose, offset and covariance when there is one).
    pub results: Vec<CalibrationResult>,
    /// Each lidar's map refinement (`None` for the reference, and where it did not run).
    pub refinements: Vec<Option<MapRefinement>>,
    /// Each lidar's mount over time (`None` where `window.enabled` is off or nothing could
    /// be fitted).
    pub windows: Option<Windows>,
    /// Wall time of each stage [s].
    pub timings: Vec<(String, f64)>,
    /// What was skipped or fixed, over all stages.
    pub diagnostics: Diagnostics,
}

/// A rig needs at least this many lidars.
pub const MIN_LIDARS: usize = 2;

/// Calibrate every lidar of `inputs` against `reference` (default: the first).
pub fn calibrate_rig(
    inputs: &[LidarInput],
    reference: Option<&str>,
    config: &Config,
    progress: &mut dyn Progress,
) -> Result<RigCalibration, PipelineError> {
    calibrate_rig_with(inputs, reference, false, config, progress)
}

/// [`calibrate_rig`], and with `tf_static` the recordings' static transforms as priors (see
/// [`priors::tf_priors`]).
pub fn calibrate_rig_with(
    inputs: &[LidarInput],
    reference: Option<&str>,
    tf_static: bool,
    config: &Config,
    progress: &mut dyn Progress,
) -> Result<RigCalibration, PipelineError> {
    config.validate()?;
    let lidars = inputs::ordered(inputs, reference)?;
    let names: Vec<String> = lidars.iter().map(|l| l.name.clone()).collect();
    let n = lidars.len();
    let mut diagnostics = Diagnostics::default();
    let mut timings = Vec::new();
    let tracks = motion::tracks(&lidars, config, progress, &mut diagnostics, &mut timings)?;
    let priors = if tf_static {
        priors::tf_priors(&lidars, &mut diagnostics)?
    } else {
        vec![vec![None; n]; n]
    };
    let scanned: Vec<bool> = lidars
        .iter()
        .map(|l| match l.source {
            LidarSource::Scans(_) => true,
            LidarSource::Recording { .. } => l.scans,
            _ => false,
        })
        .collect();
    let mut pairwise = pairs::calibrate_pairs(
        (&names, &tracks, &priors, &scanned),
        config,
        progress,
        &mut diagnostics,
        &mut timings,
    )?;
    let models: Vec<_> = pairwise
        .iter()
        .map(|p| (p.i, p.j, &p.calibration.time))
        .collect();
    if let Some(kind) = clock::jump_attribution(&names, &models) {
        diagnostics.push(1, kind);
    }
    let mut joint = match n >= 3 {
        true => Some(timed("joint estimate", progress, &mut timings, || {
            pairs::joint_of(n, &pairwise)
        })?),
        false => None,
    };
    let refinements = match config.refine.enabled {
        true => timed("map refinement", progress, &mut timings, || {
            refine::refine_rig(
                (&lidars, &tracks),
                &mut pairwise,
                joint.as_mut(),
                config,
                &mut diagnostics,
            )
        })?,
        false => vec![None; n],
    };
    let mut results = results::results(&lidars, &pairwise, joint.as_ref(), &refinements, config)?;
    let windows = timed("windows", progress, &mut timings, || {
        Ok(window::mount_over_time(
            &names,
            &pairwise,
            &refinements,
            &mut results,
            config,
            &mut diagnostics,
        ))
    })?;
    Ok(RigCalibration {
        names,
        inputs: lidars.iter().map(|l| l.input.clone()).collect(),
        tracks,
        pairwise,
        joint,
        results,
        refinements,
        windows,
        timings,
        diagnostics,
    })
}

/// Run `stage` as one step of the progress, its wall time recorded.
fn timed<T>(
    stage: &str,
    progress: &mut dyn Progress,
    timings: &mut Vec<(String, f64)>,
    f: impl FnOnce() -> Result<T, PipelineError>,
) -> Result<T, PipelineError> {
    let start = Instant::now();
    progress.start(stage, 0);
    let out = f()?;
    let seconds = start.elapsed().as_secs_f64();
    progress.finish(stage, seconds);
    timings.push((stage.to_string(), seconds));
    Ok(out)
}
