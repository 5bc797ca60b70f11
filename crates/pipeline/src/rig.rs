//! `calibrate`: raw recordings of a rig of lidars to every lidar's extrinsic and clock offset
//! against the reference. Each lidar's motion comes from its scan folder (the odometry) or a
//! trajectory file; every lidar is calibrated against the reference ([`calibrate_pair`]: time
//! alignment and hand-eye); with three or more lidars every other pair is calibrated too and
//! one joint estimate ([`crate::joint`]) makes the rig cycle-consistent.

use crate::calibrate::{calibrate_pair, PairCalibration, Track, TrackFiles};
use crate::config::Config;
use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use crate::joint::{joint_estimate, JointEstimate, Mat7, Measurement};
use crate::map_refine::{refine_lidar, LidarScans, RigState};
use crate::odometry::{odometry_of_folder, odometry_of_recording, OdometryOutput};
use crate::progress::Progress;
use crate::recording::{bag_trajectory, frame_of, static_transforms, StampSource};
use crate::result::to_result;
use lidarcal_core::{CalibrationResult, FramePair, Mat6, Vec6};
use lidarcal_handeye::Prior;
use lidarcal_refine::Clock;
use std::path::PathBuf;
use std::time::Instant;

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

    /// True when the odometry runs over it.
    pub fn is_scans(&self) -> bool {
        match self {
            LidarSource::Scans(_) => true,
            LidarSource::Trajectory(_) => false,
            LidarSource::Recording { path, topic, .. } => lidarcal_bag::Bag::open(path)
                .and_then(|b| b.require_topic(topic))
                .map(|t| {
                    lidarcal_bag::info::usable_as(&t.msg_type)
                        .is_some_and(|u| u.starts_with("scans"))
                })
                .unwrap_or(false),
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
    /// Wall time of each stage [s].
    pub timings: Vec<(String, f64)>,
    /// What was skipped or fixed, over all stages.
    pub diagnostics: Diagnostics,
}

/// A rig needs at least this many lidars.
pub const MIN_LIDARS: usize = 2;

/// Check the names and order the inputs with the reference first.
fn ordered<'a>(
    inputs: &'a [LidarInput],
    reference: Option<&str>,
) -> Result<Vec<&'a LidarInput>, PipelineError> {
    if inputs.len() < MIN_LIDARS {
        return Err(PipelineError::Input(format!(
            "calibrate needs at least {MIN_LIDARS} lidars (--lidar NAME=PATH, once per lidar), got {}",
            inputs.len()
        )));
    }
    for (k, l) in inputs.iter().enumerate() {
        lidarcal_core::check_name(&l.name)?;
        if inputs[..k].iter().any(|o| o.name == l.name) {
            return Err(PipelineError::Input(format!(
                "two lidars are named '{}': each --lidar needs its own name",
                l.name
            )));
        }
    }
    let r = match reference {
        None => 0,
        Some(name) => inputs.iter().position(|l| l.name == name).ok_or_else(|| {
            PipelineError::Input(format!(
                "reference '{name}' is not one of the lidars ({})",
                inputs
                    .iter()
                    .map(|l| l.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?,
    };
    let mut out = vec![&inputs[r]];
    out.extend(
        inputs
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != r)
            .map(|(_, l)| l),
    );
    Ok(out)
}

/// A lidar's motion: its odometry, or its trajectory file.
fn track_of(
    lidar: &LidarInput,
    config: &Config,
    progress: &mut dyn Progress,
    diagnostics: &mut Diagnostics,
) -> Result<Track, PipelineError> {
    let named = |e: PipelineError| PipelineError::Input(format!("lidar '{}': {e}", lidar.name));
    let from_odometry = |odo: OdometryOutput, origin: String, diagnostics: &mut Diagnostics| {
        // Only a narrow scene's fit is said: it ran with other lengths than the defaults.
        if let (Some(line), Some(false)) = (
            crate::odometry::describe_fit(&odo),
            odo.scene.map(|s| s.is_open()),
        ) {
            diagnostics.notice(1, format!("lidar '{}': {line}", lidar.name));
        }
        for w in odo.diagnostics.iter() {
            diagnostics.relay(w, format!("lidar '{}': {}", lidar.name, w.message));
        }
        Track {
            origin,
            trajectory: odo.trajectory,
            covariances: Some((
                format!("motion covariances of lidar '{}'", lidar.name),
                odo.covariances,
            )),
            assumed_times: false,
            odometry: Some(odo.params),
        }
    };
    match &lidar.source {
        LidarSource::Scans(dir) => {
            let odo = odometry_of_folder(dir, None, &config.odometry, progress).map_err(named)?;
            let origin = format!("odometry of lidar '{}' ({})", lidar.name, dir.display());
            Ok(from_odometry(odo, origin, diagnostics))
        }
        LidarSource::Recording {
            path,
            topic,
            stamps,
        } => {
            if lidar.source.is_scans() {
                let odo = odometry_of_recording(path, topic, *stamps, &config.odometry, progress)
                    .map_err(named)?;
                let origin = format!(
                    "odometry of lidar '{}' ({}:{topic})",
                    lidar.name,
                    path.display()
                );
                Ok(from_odometry(odo, origin, diagnostics))
            } else {
                let mut here = Diagnostics::default();
                let trajectory = bag_trajectory(path, topic, *stamps, &mut here).map_err(named)?;
                for w in here.iter() {
                    diagnostics.relay(w, format!("lidar '{}': {}", lidar.name, w.message));
                }
                Ok(Track {
                    origin: format!("lidar '{}' ({}:{topic})", lidar.name, path.display()),
                    trajectory,
                    covariances: None,
                    assumed_times: false,
                    odometry: None,
                })
            }
        }
        LidarSource::Trajectory(files) => {
            let mut here = Diagnostics::default();
            let mut track = files.read(&mut here).map_err(named)?;
            for w in here.iter() {
                diagnostics.relay(w, format!("lidar '{}': {}", lidar.name, w.message));
            }
            track.origin = format!("lidar '{}' ({})", lidar.name, track.origin);
            Ok(track)
        }
    }
}

type Motion = (Result<Track, PipelineError>, f64, Diagnostics);

/// Every lidar's motion. Trajectory files are read in turn; scan folders run their odometry
/// side by side, one thread each (with fewer cores than lidars, each scan's sums serial),
/// reported as one stage: with one core per lidar or fewer, running them in turn would leave
/// the cores idle while a reader thread waits on the disk or a serial part of a scan runs.
/// Each odometry is the same to the last bit run alone or beside the others.
fn motions(lidars: &[&LidarInput], config: &Config, progress: &mut dyn Progress) -> Vec<Motion> {
    let timed = |l: &LidarInput, progress: &mut dyn Progress| {
        let start = Instant::now();
        let mut found = Diagnostics::default();
        let track = track_of(l, config, progress, &mut found);
        (track, start.elapsed().as_secs_f64(), found)
    };
    let folders = lidars.iter().filter(|l| l.source.is_scans()).count();
    if folders < 2 {
        return lidars.iter().map(|l| timed(l, progress)).collect();
    }
    let stage = format!("odometry of {folders} lidars side by side");
    progress.start(&stage, 0);
    let start = Instant::now();
    // A core per lidar or less: each odometry's threads (reading, two passes) fill the cores;
    // splitting a scan's sums across them as well only adds waits (see
    // `OdometryParams::parallel`; the result is the same to the bit).
    let mut side_by_side = config.clone();
    side_by_side.odometry.parallel = folders < rayon::current_num_threads();
    let timed = |l: &LidarInput, progress: &mut dyn Progress| {
        let start = Instant::now();
        let mut found = Diagnostics::default();
        let track = track_of(l, &side_by_side, progress, &mut found);
        (track, start.elapsed().as_secs_f64(), found)
    };
    let out: Vec<Motion> = std::thread::scope(|scope| {
        let handles: Vec<_> = lidars
            .iter()
            .map(|l| scope.spawn(|| timed(l, &mut crate::progress::Silent)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("an odometry thread panicked"))
            .collect()
    });
    progress.finish(&stage, start.elapsed().as_secs_f64());
    out
}

/// A solved offset's variance when it was given (not estimated): tiny, so that the joint
/// estimate keeps it, but positive, so that the 7x7 covariance can be inverted [s^2].
const GIVEN_OFFSET_VARIANCE_S2: f64 = 1e-14;

fn measurement(i: usize, j: usize, c: &PairCalibration) -> Measurement {
    let variance = c.time.variance_s2.max(GIVEN_OFFSET_VARIANCE_S2);
    let mut t = c.time.clone();
    t.variance_s2 = variance;
    Measurement {
        i,
        j,
        i_from_j: c.solution.a_from_b,
        offset_s: c.time.offset_s,
        covariance: t.joint_covariance(&c.solution.covariance),
        held: held_directions(c),
    }
}

/// The directions a pair held: the complement of the hand-eye's observable basis, and the
/// clock offset when it was not determined.
fn held_directions(c: &PairCalibration) -> Vec<nalgebra::SVector<f64, 7>> {
    let basis = &c.solution.observability.observable_basis;
    let mut out = Vec::new();
    let observed = if basis.ncols() == 0 {
        nalgebra::Matrix6::zeros()
    } else {
        let b = nalgebra::DMatrix::from(basis.clone());
        let p = &b * b.transpose();
        nalgebra::Matrix6::from_fn(|r, k| p[(r, k)])
    };
    let eig = nalgebra::SymmetricEigen::new(nalgebra::Matrix6::identity() - observed);
    for (k, v) in eig.eigenvalues.iter().enumerate() {
        if *v > 0.5 {
            let d = eig.eigenvectors.column(k);
            out.push(nalgebra::SVector::<f64, 7>::from_fn(|r, _| {
                if r < 6 {
                    d[r]
                } else {
                    0.0
                }
            }));
        }
    }
    if matches!(c.time.status, crate::time::TimeStatus::Unobservable { .. }) {
        out.push(nalgebra::SVector::<f64, 7>::from_fn(|r, _| {
            if r == 6 {
                1.0
            } else {
                0.0
            }
        }));
    }
    out
}

/// Calibrate every lidar of `inputs` against `reference` (default: the first).
pub fn calibrate_rig(
    inputs: &[LidarInput],
    reference: Option<&str>,
    config: &Config,
    progress: &mut dyn Progress,
) -> Result<RigCalibration, PipelineError> {
    calibrate_rig_with(inputs, reference, false, config, progress)
}

/// The priors of every pair from the recordings' `/tf_static`: for lidars given as bag
/// topics, the transform between their messages' frames, when a recording's static
/// transforms connect them. They hold what the motion cannot determine (and nothing else).
fn tf_priors(
    lidars: &[&LidarInput],
    diagnostics: &mut Diagnostics,
) -> Result<Vec<Vec<Option<Prior>>>, PipelineError> {
    let n = lidars.len();
    let mut frames: Vec<Option<String>> = vec![None; n];
    let mut trees = Vec::new();
    for (k, l) in lidars.iter().enumerate() {
        if let LidarSource::Recording { path, topic, .. } = &l.source {
            frames[k] = frame_of(path, topic)?;
            if !trees.iter().any(|(p, _): &(PathBuf, _)| p == path) {
                if let Some(t) = static_transforms(path)? {
                    trees.push((path.clone(), t));
                }
            }
        }
    }
    let mut out = vec![vec![None; n]; n];
    for i in 0..n {
        for j in 0..n {
            let (Some(fi), Some(fj)) = (&frames[i], &frames[j]) else {
                continue;
            };
            if i == j {
                continue;
            }
            if let Some((origin, pose)) = trees
                .iter()
                .find_map(|(_, t)| t.lookup(fi, fj).map(|p| (t.origin.clone(), p)))
            {
                if i < j {
                    diagnostics.warn(1, format!("{} in {}: the static transform {fi} <- {fj} of {origin} holds the directions the motion cannot determine", lidars[j].name, lidars[i].name));
                }
                out[i][j] = Some(Prior {
                    a_from_b: pose,
                    covariance: None,
                });
            }
        }
    }
    Ok(out)
}

/// [`calibrate_rig`], and with `tf_static` the recordings' static transforms as priors (see
/// [`tf_priors`]).
pub fn calibrate_rig_with(
    inputs: &[LidarInput],
    reference: Option<&str>,
    tf_static: bool,
    config: &Config,
    progress: &mut dyn Progress,
) -> Result<RigCalibration, PipelineError> {
    config.validate()?;
    let lidars = ordered(inputs, reference)?;
    let names: Vec<String> = lidars.iter().map(|l| l.name.clone()).collect();
    let mut diagnostics = Diagnostics::default();
    let mut timings = Vec::new();
    let mut tracks = Vec::new();
    for (l, (track, seconds, found)) in lidars.iter().zip(motions(&lidars, config, progress)) {
        tracks.push(track?);
        diagnostics.append(found);
        timings.push((format!("motion of {}", l.name), seconds));
    }
    let n = lidars.len();
    let priors = if tf_static {
        tf_priors(&lidars, &mut diagnostics)?
    } else {
        vec![vec![None; n]; n]
    };
    let mut order: Vec<(usize, usize)> = (1..n).map(|k| (0, k)).collect();
    if n >= 3 {
        order.extend((1..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))));
    }
    let mut pairwise = Vec::new();
    for (i, j) in order {
        let stage = format!(
            "time alignment and hand-eye of {} against {}",
            names[j], names[i]
        );
        progress.start(&stage, 0);
        let start = Instant::now();
        let frames = FramePair::new(&names[i], &names[j]);
        let calibration = calibrate_pair(
            &tracks[i],
            &tracks[j],
            &frames,
            priors[i][j].as_ref(),
            config,
        )
        .map_err(|e| {
            // No pair turned at all: the rig stood still, which a snapshot calibrates.
            let parked = matches!(
                &e,
                PipelineError::HandEye(lidarcal_handeye::HandEyeError::TooFewInformativePairs {
                    informative: 0,
                    ..
                })
            );
            PipelineError::Input(format!(
                "calibrating {} against {}: {e}{}{}",
                tracks[j].origin,
                tracks[i].origin,
                if parked {
                    " (a rig that stood still is calibrated from one scan per lidar: lidarcal snapshot, when the lidars see common surfaces)"
                } else {
                    ""
                },
                diagnostics.as_clause("reading the lidars")
            ))
        })?;
        let seconds = start.elapsed().as_secs_f64();
        progress.finish(&stage, seconds);
        timings.push((stage, seconds));
        for w in calibration.diagnostics.iter() {
            diagnostics.relay(
                w,
                format!("{} against {}: {}", names[j], names[i], w.message),
            );
        }
        pairwise.push(PairOutcome { i, j, calibration });
    }
    let jumps: Vec<_> = pairwise
        .iter()
        .map(|p| (p.i, p.j, p.calibration.time.jump.as_ref()))
        .collect();
    if let Some(m) = crate::rig_clock::jump_attribution(&names, &jumps) {
        diagnostics.warn(1, m);
    }
    let joint = if n >= 3 {
        let start = Instant::now();
        progress.start("joint estimate", 0);
        let ms: Vec<Measurement> = pairwise
            .iter()
            .map(|p| measurement(p.i, p.j, &p.calibration))
            .collect();
        let e = joint_estimate(n, &ms)
            .map_err(|e| PipelineError::Input(format!("joint estimate: {e}")))?;
        let seconds = start.elapsed().as_secs_f64();
        progress.finish("joint estimate", seconds);
        timings.push(("joint estimate".into(), seconds));
        Some(e)
    } else {
        None
    };
    let mut joint = joint;
    let refinements = if config.refine.enabled {
        let start = Instant::now();
        progress.start("map refinement", 0);
        let r = refine_rig(
            &lidars,
            &tracks,
            &mut pairwise,
            joint.as_mut(),
            config,
            &mut diagnostics,
        )?;
        let seconds = start.elapsed().as_secs_f64();
        progress.finish("map refinement", seconds);
        timings.push(("map refinement".into(), seconds));
        r
    } else {
        vec![None; n]
    };
    let results: Vec<lidarcal_core::CalibrationResult> = (1..n)
        .map(|k| {
            let mut res = result_of(k, &pairwise, joint.as_ref(), config);
            if let Some(m) = &refinements[k] {
                res.method = format!(
                    "{} + map ({} of {} keyframes)",
                    res.method, m.used, m.keyframes
                );
                recovered_by_map(&mut res, m);
                let (pose, offset_s, offset_std_s) = m.map_estimate;
                let q = pose.rotation;
                let t = pose.translation.vector;
                res.map_refinement = Some(lidarcal_core::result::MapEstimateJson {
                    keyframes: m.keyframes,
                    used: m.used,
                    outliers: m.outliers,
                    translation_m: [t.x, t.y, t.z],
                    rotation_xyzw: [q.i, q.j, q.k, q.w],
                    std: m.map_std.into(),
                    time_offset_s: offset_s,
                    time_offset_std_s: offset_std_s,
                    disagreement: m.disagreement,
                    directions: m.directions,
                    motion_scale: m.motion_scale,
                });
            }
            res
        })
        .collect();
    for r in &results {
        if let Some(field) = r.non_finite_field() {
            let child = lidars.iter().find(|l| l.name == r.child_frame);
            let from: Vec<String> = child
                .map(|l| l.source.paths())
                .unwrap_or_default()
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            return Err(PipelineError::Input(format!(
                "the estimate of {} in {} is not finite ({field}): its inputs ({}, and {}'s) hold values that swamp the solve; check them for absurd poses or covariances",
                r.child_frame,
                r.parent_frame,
                from.join(", "),
                r.parent_frame
            )));
        }
    }
    Ok(RigCalibration {
        names,
        tracks,
        pairwise,
        joint,
        results,
        refinements,
        timings,
        diagnostics,
    })
}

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
    /// Directions the motion could not determine that the map did (translations: a planar
    /// rig's height), right perturbation, with the fused standard deviation along each.
    pub recovered: Vec<(Vec6, f64)>,
    /// The motion's and the map's disagreement (squared Mahalanobis distance) ...
    pub disagreement: f64,
    /// ... over this many directions, and the factor the motion's covariance was scaled by.
    pub directions: usize,
    /// See [`lidarcal_core::result::MapEstimateJson::motion_scale`].
    pub motion_scale: f64,
}

/// The directions of `res` the motion could not determine and the map refinement `m` did:
/// no longer reported unobservable, and a warning says so, with the map's uncertainty.
fn recovered_by_map(res: &mut CalibrationResult, m: &MapRefinement) {
    let mut notes = Vec::new();
    res.observability.unobservable.retain(|d| {
        let p = Vec6::from_column_slice(&d.perturbation);
        match m.recovered.iter().find(|(u, _)| p.dot(u).abs() > 0.99) {
            Some((_, std)) => {
                notes.push(format!(
                    "{}: the motion could not determine it ({}); the map refinement did, to {:.1} mm (1 sigma)",
                    d.label,
                    d.reason,
                    std * 1e3
                ));
                false
            }
            None => true,
        }
    });
    res.observability.degenerate = !res.observability.unobservable.is_empty();
    res.warnings.extend(notes);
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

/// The map refinement of every lidar against the reference, fused into the joint estimate
/// (three or more lidars) or the pair's (see [`crate::map_refine`]).
fn refine_rig(
    lidars: &[&LidarInput],
    tracks: &[Track],
    pairwise: &mut [PairOutcome],
    joint: Option<&mut JointEstimate>,
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<Vec<Option<MapRefinement>>, PipelineError> {
    let n = lidars.len();
    let trajectories: Vec<&lidarcal_core::Trajectory> =
        tracks.iter().map(|t| &t.trajectory).collect();
    let mut state = match &joint {
        Some(e) => RigState {
            ref_from: e.ref_from[1..].to_vec(),
            offsets_s: e.offsets_s[1..].to_vec(),
            covariance: e.covariance.clone(),
        },
        None => {
            let c = &pairwise[0].calibration;
            let mut p = nalgebra::DMatrix::<f64>::zeros(7, 7);
            for r in 0..6 {
                for s in 0..6 {
                    p[(r, s)] = c.solution.covariance[(r, s)];
                }
                p[(r, 6)] = c.time.cross[r];
                p[(6, r)] = c.time.cross[r];
            }
            p[(6, 6)] = c.time.variance_s2.max(GIVEN_OFFSET_VARIANCE_S2);
            RigState {
                ref_from: vec![c.solution.a_from_b],
                offsets_s: vec![c.time.offset_s],
                covariance: p,
            }
        }
    };
    let mut out = vec![None; n];
    let Some(reference) = scans_of(lidars[0])? else {
        return Ok(out);
    };
    let scans = |l: &LidarInput| matches!(l.source, LidarSource::Scans(_));
    let reference = LidarScans {
        name: &lidars[0].name,
        source: reference.as_ref(),
        random_access: scans(lidars[0]),
        trajectory: trajectories[0],
    };
    for k in 1..n {
        let Some(other) = scans_of(lidars[k])? else {
            continue;
        };
        let other = LidarScans {
            name: &lidars[k].name,
            source: other.as_ref(),
            random_access: scans(lidars[k]),
            trajectory: trajectories[k],
        };
        let held: Vec<Vec6> = pairwise
            .iter()
            .find(|p| p.i == 0 && p.j == k)
            .map(|p| {
                p.calibration
                    .solution
                    .observability
                    .unobservable
                    .iter()
                    .map(|d| d.direction)
                    .collect()
            })
            .unwrap_or_default();
        // A clock rate the pair estimated places the keyframes too (its offset is the one at
        // the rate's reference time); estimated or only tested (then 0), its variance goes
        // into the map's covariance. An estimated jump alike (the offset holds after it).
        let time = pairwise
            .iter()
            .find(|p| p.i == 0 && p.j == k)
            .map(|p| &p.calibration.time);
        let mut clock = match time.and_then(|t| t.rate.as_ref()) {
            Some(r) => Clock {
                offset_s: state.offsets_s[k - 1],
                rate: if r.estimated { r.rate } else { 0.0 },
                reference_s: r.reference_s,
                rate_variance: r.variance,
                jump: None,
            },
            None => Clock::constant(state.offsets_s[k - 1]),
        };
        clock.jump = time
            .and_then(|t| t.jump.as_ref())
            .filter(|j| j.estimated)
            .map(|j| lidarcal_refine::ClockJump {
                at_s: j.at_s,
                size_s: j.size_s,
                variance_s2: j.variance_s2,
            });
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
        // The keyframes searched the held translations (a planar rig's height): the map
        // speaks for them. Held rotations stay held.
        let still_held: Vec<Vec6> = held
            .iter()
            .filter(|u| u.fixed_rows::<3>(3).norm() > 1e-6 * u.fixed_rows::<3>(0).norm())
            .copied()
            .collect();
        let Some(fused) = state.fuse(k, &r, &still_held) else {
            diagnostics.warn(1, format!("map refinement of {} against {}: its covariance could not be fused (not positive definite); the extrinsic is the motion estimate alone", lidars[k].name, lidars[0].name));
            continue;
        };
        if fused.motion_scale > 1.0
            && fused.disagreement > crate::map_refine::CHI2_99[fused.dof - 1]
        {
            diagnostics.warn(1, format!("map refinement of {} against {}: the motion's estimate and the map's disagree (squared Mahalanobis distance {:.1} over {} directions, beyond the chi-square 99% quantile {:.1}); the motion's covariance was scaled by {:.2} before fusing, so the result leans on the map (a direct measurement; the motion's systematic errors come from the odometries)", lidars[k].name, lidars[0].name, fused.disagreement, fused.dof, crate::map_refine::CHI2_99[fused.dof - 1], fused.motion_scale));
        }
        let correction = fused.correction;
        out[k] = Some(MapRefinement {
            keyframes: r.keyframes,
            used: r.used,
            outliers: r.outliers,
            correction,
            map_std: Vec6::from_fn(|i, _| r.covariance[(i, i)].max(0.0).sqrt()),
            map_estimate: (
                r.a_from_b,
                r.offset_s,
                r.covariance_with_time[(6, 6)].max(0.0).sqrt(),
            ),
            recovered: held
                .iter()
                .filter(|u| !still_held.contains(u))
                .map(|u| {
                    let u = u.normalize();
                    let o = 7 * (k - 1);
                    let block = Mat6::from_fn(|r, c| state.covariance[(o + r, o + c)]);
                    (u, (u.transpose() * block * u)[(0, 0)].max(0.0).sqrt())
                })
                .collect(),
            disagreement: fused.disagreement,
            directions: fused.dof,
            motion_scale: fused.motion_scale,
        });
    }
    // The fused state back where the results come from.
    match joint {
        Some(e) => {
            e.ref_from[1..].copy_from_slice(&state.ref_from);
            e.offsets_s[1..].copy_from_slice(&state.offsets_s);
            e.covariance = state.covariance.clone();
        }
        None => {
            let c = &mut pairwise[0].calibration;
            let p = &state.covariance;
            c.solution.a_from_b = state.ref_from[0];
            c.solution.covariance = Mat6::from_fn(|r, s| p[(r, s)]);
            if c.time.variance_s2 > 0.0 {
                c.time.offset_s = state.offsets_s[0];
                c.time.variance_s2 = p[(6, 6)];
                c.time.cross = Vec6::from_fn(|r, _| p[(r, 6)]);
            }
        }
    }
    Ok(out)
}

/// The scans of a lidar, when it has scans (not a trajectory file or a topic of poses).
fn scans_of(
    lidar: &LidarInput,
) -> Result<Option<Box<dyn lidarcal_odometry::ScanSource>>, PipelineError> {
    match &lidar.source {
        LidarSource::Scans(dir) => Ok(Some(Box::new(crate::source::FolderSource::open(
            dir, None,
        )?))),
        LidarSource::Recording {
            path,
            topic,
            stamps,
        } if lidar.source.is_scans() => Ok(Some(Box::new(crate::recording::BagScans::open(
            path, topic, *stamps,
        )?))),
        _ => Ok(None),
    }
}

/// Lidar `k`'s result: the pairwise one against the reference, with the joint estimate's
/// pose, offset and covariance when there is one.
fn result_of(
    k: usize,
    pairwise: &[PairOutcome],
    joint: Option<&JointEstimate>,
    config: &Config,
) -> CalibrationResult {
    let p = pairwise
        .iter()
        .find(|p| p.i == 0 && p.j == k)
        .expect("every lidar is calibrated against the reference");
    let c = &p.calibration;
    let method = config.handeye.method.name();
    let Some(e) = joint else {
        let mut res = to_result(&c.solution, &c.time, method, &c.diagnostics);
        res.pair_interval_s = Some(c.pair_interval.seconds);
        return res;
    };
    let block: Mat7 = e.block(k);
    let mut solution = c.solution.clone();
    solution.a_from_b = e.ref_from[k];
    solution.covariance = Mat6::from_fn(|r, s| block[(r, s)]);
    let mut time = c.time.clone();
    time.offset_s = e.offsets_s[k];
    time.variance_s2 = block[(6, 6)];
    time.cross = Vec6::from_fn(|r, _| block[(r, 6)]);
    let mut res = to_result(&solution, &time, "joint", &c.diagnostics);
    res.method = format!("joint ({method} pairwise)");
    res.pair_interval_s = Some(c.pair_interval.seconds);
    res
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::result::UnobservableDirection;

    /// A height the map determined leaves the unobservable list, with a warning that says so;
    /// a direction it did not stays.
    #[test]
    fn a_height_the_map_recovered_is_no_longer_reported_unobservable() {
        let mut res = CalibrationResult::new(
            "lidar_a",
            "lidar_b",
            &lidarcal_core::Pose::identity(),
            "mle",
        );
        let direction = |u: [f64; 6], label: &str| UnobservableDirection {
            direction: u,
            frame: "lidar_a".into(),
            perturbation: u,
            label: label.into(),
            reason: "planar motion".into(),
        };
        res.observability.unobservable = vec![
            direction(
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                "translation along z of lidar_a",
            ),
            direction(
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                "rotation about x of lidar_b",
            ),
        ];
        res.observability.degenerate = true;
        let m = MapRefinement {
            keyframes: 60,
            used: 59,
            outliers: 0,
            correction: Vec6::zeros(),
            map_std: Vec6::zeros(),
            map_estimate: (lidarcal_core::Pose::identity(), 0.0, 1.0),
            recovered: vec![(Vec6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0), 0.0021)],
            disagreement: 3.0,
            directions: 6,
            motion_scale: 1.0,
        };
        recovered_by_map(&mut res, &m);
        assert_eq!(res.observability.unobservable.len(), 1);
        assert_eq!(
            res.observability.unobservable[0].label,
            "rotation about x of lidar_b"
        );
        assert!(res.observability.degenerate);
        assert_eq!(res.warnings.len(), 1);
        assert!(
            res.warnings[0].starts_with("translation along z of lidar_a: the motion could not")
                && res.warnings[0].contains("2.1 mm"),
            "{}",
            res.warnings[0]
        );
    }
}
