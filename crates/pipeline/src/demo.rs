//! The demo run: simulate a two-lidar robot (exact truth), run odometry on each lidar, calibrate
//! the pair by hand-eye with and without the motion covariances, and measure everything against
//! the truth. `lidarcal demo` prints it; the opt-in seed sweep repeats it. Trajectories pass
//! between the stages in memory; the odometry's files are written beside the run for the user.

use crate::calibrate::{calibrate_pair, PairCalibration, Track};
use crate::config::Config;
use crate::error::{write_error, PipelineError};
use crate::odometry::{odometry_of_folder, OdometryOutput};
use crate::progress::Progress;
use crate::simulate::{run as run_simulation, SimConfig, SimLidar};
use lidarcal_core::drift::{drift, Drift};
use lidarcal_core::{se3, FramePair, Pose};
use lidarcal_io::covariance::write_covariances;
use lidarcal_odometry::OdometryParams;
use lidarcal_sync::{PairParams, StepErrors};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Hand-eye pairs of the demo span this long: at 10 Hz a step rotates the legged robot by
/// under a degree, too little against the odometry's noise; over a few seconds its yaw sway and
/// roll swing, while the odometry's drift over the pair stays small. Session 2 (one deskewing
/// pass) measured 2.1, 2.8, 1.6 cm weighted translation error on seeds 1, 3, 6 with 2 s pairs
/// and 1.4, 1.3, 0.9 cm with 4 s. With the odometry of session 3 (two-pass deskewing,
/// clustered covariances) 3 s is better: RMS over seeds 1-10 0.060 deg / 0.91 cm against 0.071 deg /
/// 1.26 cm at 4 s, and on seeds 11-20, held out when choosing, 0.046 deg / 0.80 cm against
/// 0.049 deg / 0.95 cm (2 s and 3.5 s: 0.060 / 0.98 and 0.070 / 1.00 on seeds 1-10).
pub const DEFAULT_PAIR_INTERVAL_S: f64 = 3.0;

/// Segment lengths of the drift measure [m] (KITTI uses 100-800 m; the demo walks 60 m).
const DRIFT_SEGMENTS_M: [f64; 4] = [5.0, 10.0, 20.0, 40.0];
/// Segments start every this many poses.
const DRIFT_SEGMENT_STEP: usize = 5;

/// What odometry achieved on one simulated lidar.
#[derive(Clone, Debug)]
pub struct LidarFigures {
    /// Frame name.
    pub name: String,
    /// Fraction of its rays blocked by the robot's body.
    pub blocked_fraction: f64,
    /// Drift against the truth.
    pub drift: Drift,
    /// Median over motions of the translation standard deviation `sqrt(trace / 3)` [m].
    pub median_translation_std_m: f64,
    /// Median over motions of the rotation standard deviation `sqrt(trace / 3)` [rad].
    pub median_rotation_std_rad: f64,
    /// Odometry trajectory and covariance files written for the user.
    pub files: (PathBuf, PathBuf),
    /// Odometry wall time [s].
    pub seconds: f64,
}

/// Error of an extrinsic against the truth, split by what the motion determined.
#[derive(Clone, Copy, Debug)]
pub struct ExtrinsicError {
    /// Rotation error [rad].
    pub rotation_rad: f64,
    /// Translation error [m].
    pub translation_m: f64,
    /// The same, projected on the determined directions (equal when all are determined).
    pub determined: (f64, f64),
}

impl ExtrinsicError {
    /// Error of `output` against `truth` (`a_from_b`).
    pub fn of(output: &PairCalibration, truth: &Pose) -> Self {
        let est = output.solution.a_from_b;
        let e = se3::log(&(truth.inverse() * est));
        let basis = &output.solution.observability.observable_basis;
        let proj = basis * (basis.transpose() * nalgebra::DVector::from_column_slice(e.as_slice()));
        Self {
            rotation_rad: e.fixed_rows::<3>(3).norm(),
            translation_m: (est.translation.vector - truth.translation.vector).norm(),
            determined: (proj.rows(3, 3).norm(), proj.rows(0, 3).norm()),
        }
    }
}

/// Everything the demo measured.
#[derive(Clone, Debug)]
pub struct DemoFigures {
    /// Per lidar.
    pub lidars: Vec<LidarFigures>,
    /// Hand-eye with the motion covariances.
    pub weighted: PairCalibration,
    /// Hand-eye with noise levels estimated from the residuals instead.
    pub unweighted: PairCalibration,
    /// Errors of the two against the truth.
    pub errors: (ExtrinsicError, ExtrinsicError),
    /// The true `first_from_second`.
    pub truth: Pose,
    /// The pair's frames.
    pub frames: FramePair,
    /// Simulation wall time [s].
    pub simulation_seconds: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Odometry settings for tunnels and rooms: the defaults' voxels (1 m map, 0.6 m scan, 3 m
/// coarse) suit roads; a 6 m wide tunnel needs finer ones (measured on the demo run: hand-eye
/// error 4.2 cm with the defaults, 1.6 cm with these).
pub fn underground_odometry() -> OdometryParams {
    OdometryParams {
        map_voxel_m: 0.5,
        scan_voxel_m: 0.3,
        coarse_voxel_m: 2.0,
        ..Default::default()
    }
}

/// The demo's config tree: underground odometry, pairs spanning `pair_interval_s` with
/// map-anchored step errors, every other section at its default.
pub fn demo_config(pair_interval_s: f64) -> Config {
    Config {
        odometry: underground_odometry(),
        pairs: PairParams {
            interval_s: pair_interval_s,
            step_errors: StepErrors::MapAnchored,
        },
        ..Default::default()
    }
}

/// Drift and median motion uncertainty of one lidar's odometry against its truth.
fn figures_of(
    lidar: &SimLidar,
    odo: &OdometryOutput,
    files: (PathBuf, PathBuf),
    seconds: f64,
) -> Result<LidarFigures, PipelineError> {
    // Pair each estimated pose with the true one at its instant (stamps carry the clock
    // offset; odometry stamps a pose at its sweep's middle, between two true scan starts).
    let (mut reference, mut estimate) = (Vec::new(), Vec::new());
    for p in &odo.trajectory.poses {
        if let Some(truth) = lidar.truth.pose_at(p.t_s - lidar.clock_offset_s) {
            reference.push(truth);
            estimate.push(p.world_from_sensor);
        }
    }
    let Some(d) = drift(&reference, &estimate, &DRIFT_SEGMENTS_M, DRIFT_SEGMENT_STEP) else {
        return Err(PipelineError::Input(format!(
            "{}: the odometry covers too short a path to measure drift",
            lidar.name
        )));
    };
    let stds = |block: usize| {
        median(
            odo.covariances
                .iter()
                .map(|c| (c.covariance.fixed_view::<3, 3>(block, block).trace() / 3.0).sqrt())
                .collect(),
        )
    };
    Ok(LidarFigures {
        name: lidar.name.clone(),
        blocked_fraction: lidar.blocked_fraction,
        drift: d,
        median_translation_std_m: stds(0),
        median_rotation_std_rad: stds(3),
        files,
        seconds,
    })
}

/// Simulate `sim` under `out`, run odometry and hand-eye with `config`, and measure against
/// the truth.
pub fn run(
    sim: &SimConfig,
    config: &Config,
    out: &Path,
    progress: &mut dyn Progress,
) -> Result<DemoFigures, PipelineError> {
    config.validate()?;
    if sim.lidar.len() < 2 {
        return Err(PipelineError::Input(format!(
            "the demo needs two lidars, the config has {}",
            sim.lidar.len()
        )));
    }
    let start = Instant::now();
    // The demo owns its `sim` folder: clear an earlier demo's (recognised by its truth.json).
    let sim_dir = out.join("sim");
    if sim_dir.join("truth.json").is_file() {
        std::fs::remove_dir_all(&sim_dir).map_err(|e| write_error(&sim_dir, e))?;
    }
    progress.start("simulation", 0);
    let lidars_sim = run_simulation(sim, &sim_dir)?;
    let simulation_seconds = start.elapsed().as_secs_f64();
    progress.finish("simulation", simulation_seconds);
    let mut lidars = Vec::new();
    let mut tracks = Vec::new();
    for l in &lidars_sim[..2] {
        let start = Instant::now();
        let odo = odometry_of_folder(&l.scans, None, &config.odometry, progress)?;
        let seconds = start.elapsed().as_secs_f64();
        let tum = out.join(format!("odometry_{}.tum", l.name));
        let cov = out.join(format!("odometry_{}.cov", l.name));
        lidarcal_io::write_tum(&tum, &odo.trajectory)?;
        write_covariances(&cov, &odo.covariances)?;
        lidars.push(figures_of(l, &odo, (tum, cov), seconds)?);
        tracks.push(Track {
            origin: format!("odometry of {}", l.name),
            trajectory: odo.trajectory,
            covariances: Some((format!("motion covariances of {}", l.name), odo.covariances)),
            assumed_times: false,
        });
    }
    let frames = FramePair::new(&lidars_sim[0].name, &lidars_sim[1].name);
    let weighted = calibrate_pair(&tracks[0], &tracks[1], &frames, None, config)?;
    let without = |t: &Track| Track {
        covariances: None,
        ..t.clone()
    };
    let unweighted = calibrate_pair(
        &without(&tracks[0]),
        &without(&tracks[1]),
        &frames,
        None,
        config,
    )?;
    let truth = lidars_sim[1].parent_from_lidar;
    let errors = (
        ExtrinsicError::of(&weighted, &truth),
        ExtrinsicError::of(&unweighted, &truth),
    );
    Ok(DemoFigures {
        frames,
        lidars,
        weighted,
        unweighted,
        errors,
        truth,
        simulation_seconds,
    })
}
