//! The demo run: simulate a robot with three lidars whose clocks differ (exact truth), run
//! `calibrate` on their scan folders ([`crate::rig::calibrate_rig`]: odometry per lidar, time
//! alignment, hand-eye of every pair, the joint estimate), and measure every extrinsic, clock
//! offset and odometry against the truth. `lidarcal demo` prints it; the opt-in seed sweep
//! repeats it.

use crate::calibrate::Track;
use crate::config::Config;
use crate::error::PipelineError;
use crate::export::write_rig;
use crate::output::OutputFolder;
use crate::progress::Progress;
use crate::rig::{calibrate_rig, LidarInput, LidarSource, RigCalibration};
use crate::simulate::{simulate_into, SimConfig, SimLidar};
use lidarcal_core::drift::{drift, Drift};
use lidarcal_core::{se3, Pose};
use lidarcal_odometry::OdometryParams;
use lidarcal_sync::{PairParams, StepErrors};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `demo --shift` knocks lidar_c's mount by this much [deg] ...
pub const KNOCK_DEG: f64 = 1.0;
/// ... about this axis of its own frame (normalised).
const KNOCK_AXIS: [f64; 3] = [0.6, -0.5, 0.62];

/// `config` with lidar_c's mount knocked by [`KNOCK_DEG`] halfway through the run.
pub fn knock(config: &mut SimConfig) {
    let axis = lidarcal_core::Vec3::from(KNOCK_AXIS).normalize();
    let q = nalgebra::UnitQuaternion::from_scaled_axis(axis * KNOCK_DEG.to_radians());
    let (r, p, y) = q.euler_angles();
    let at = 0.5 * config.duration_s;
    if let Some(l) = config.lidar.iter_mut().find(|l| l.name == "lidar_c") {
        l.mount_shift_at_s = Some(at);
        l.mount_shift_rpy_deg = [r.to_degrees(), p.to_degrees(), y.to_degrees()];
    }
}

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
    /// Error of `estimate` against `truth` (`a_from_b`); `basis` spans the directions the
    /// motion determined (6 x k, right perturbation).
    pub fn of(estimate: &Pose, truth: &Pose, basis: &nalgebra::DMatrix<f64>) -> Self {
        let e = se3::log(&(truth.inverse() * estimate));
        let proj = basis * (basis.transpose() * nalgebra::DVector::from_column_slice(e.as_slice()));
        Self {
            rotation_rad: e.fixed_rows::<3>(3).norm(),
            translation_m: (estimate.translation.vector - truth.translation.vector).norm(),
            determined: (proj.rows(3, 3).norm(), proj.rows(0, 3).norm()),
        }
    }
}

/// One calibrated lidar of the demo against the truth.
#[derive(Clone, Debug)]
pub struct LidarCheck {
    /// Frame name.
    pub name: String,
    /// The true `reference_from_lidar`.
    pub truth: Pose,
    /// The true clock offset against the reference [s].
    pub true_offset_s: f64,
    /// The estimate's error.
    pub error: ExtrinsicError,
    /// Estimated minus true clock offset [s].
    pub offset_error_s: f64,
    /// The 7-dimensional NEES of the truth under the stated covariance (x y z rx ry rz dt).
    pub nees: f64,
}

/// Everything the demo measured.
#[derive(Clone, Debug)]
pub struct DemoFigures {
    /// Odometry per lidar.
    pub lidars: Vec<LidarFigures>,
    /// The calibration.
    pub rig: RigCalibration,
    /// Every lidar but the reference against the truth.
    pub checks: Vec<LidarCheck>,
    /// Loop error of the pairwise estimates `X_ab X_bc X_ac^-1` (three or more lidars): rotation
    /// [rad], translation [m]. The joint estimate's is zero by construction.
    pub pairwise_loop: Option<(f64, f64)>,
    /// Simulation wall time [s].
    pub simulation_seconds: f64,
    /// Calibration wall time (odometry and every later stage) [s].
    pub calibration_seconds: f64,
    /// `evaluate` on the run, the truth as a candidate (files in `evaluation/`).
    pub evaluation: crate::evaluate::EvaluationJson,
    /// Its wall time [s].
    pub evaluation_seconds: f64,
    /// The report (`report.html` in the demo's folder).
    pub report: PathBuf,
    /// Its wall time [s].
    pub report_seconds: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// Odometry tuned by hand for tunnels and rooms, fixed (not fitted to the scene): what
/// `bench/rig_seeds.py` compares the fitted defaults with. Finer voxels than the defaults'. With them the motions' rotations need
/// a larger floor than the defaults' 0.02 deg (`bench/odometry_nees.py` on the simulated
/// tunnel, seeds 1-8: 1.8-1.9% of the steps beyond the chi-square(6) 99.9% quantile with
/// 0.02 deg, along roll and pitch; 0.7% with 0.04 deg; on held-out seeds 21-28 2.6-2.8% ->
/// 1.6%, hand-held 1.1-1.3% -> 0.8%; BENCHMARK.md, the rotation floor), and a larger inflation than
/// the defaults' 6.0 (6.75, seeds 1-8: 0.92% / 0.84% beyond that quantile, 6.0: 0.96% /
/// 1.17%; BENCHMARK.md, the inflation). Every value is fixed: not fitted to the scene (the
/// demo's tunnel is an open scene for the fit, which would keep them anyway).
pub fn underground_odometry() -> OdometryParams {
    OdometryParams {
        map_voxel_m: 0.5,
        scan_voxel_m: 0.3,
        coarse_voxel_m: 2.0,
        covariance_floor_deg: 0.04,
        covariance_inflation: 6.75,
        fit_to_scene: false,
        ..Default::default()
    }
}

/// The demo's config tree: the defaults a user gets (the odometry fitted to the scene, the
/// pair span chosen from the data), or pairs spanning `pair_interval_s` when given.
/// (Measured against the tuned underground odometry with 3 s pairs on the same scans, seeds
/// 1-6: RMS 0.019 deg / 1.3 mm / 0.53 ms against 0.015 deg / 0.7 mm / 0.33 ms, every
/// extrinsic inside 3 sigma either way; `bench/rig_seeds.py --defaults`, BENCHMARK.md.)
pub fn demo_config(pair_interval_s: Option<f64>) -> Config {
    let mut config = Config::default();
    if let Some(s) = pair_interval_s {
        config.pairs = PairParams {
            interval_s: lidarcal_sync::PairInterval::Seconds(s),
            step_errors: StepErrors::MapAnchored,
        };
    }
    config
}

/// Drift and median motion uncertainty of one lidar's odometry against its truth.
fn figures_of(
    lidar: &SimLidar,
    track: &Track,
    seconds: f64,
) -> Result<LidarFigures, PipelineError> {
    // Pair each estimated pose with the true one at its instant (stamps carry the clock
    // offset; odometry stamps a pose at its sweep's middle, between two true scan starts).
    let (mut reference, mut estimate) = (Vec::new(), Vec::new());
    for p in &track.trajectory.poses {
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
    let rows = track.covariances.as_ref().map_or(&[][..], |c| &c.1[..]);
    let stds = |block: usize| {
        median(
            rows.iter()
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
        seconds,
    })
}

/// Simulate `sim` under `out` (`out/sim`), calibrate its lidars with `config` (outputs in
/// `out`), and measure against the truth. `out` is claimed as an [`OutputFolder`]: `force`
/// removes an earlier run's outputs first (only those its manifest names).
pub fn run(
    sim: &SimConfig,
    config: &Config,
    out: &Path,
    force: bool,
    progress: &mut dyn Progress,
) -> Result<DemoFigures, PipelineError> {
    config.validate()?;
    if sim.lidar.len() < 2 {
        return Err(PipelineError::Input(format!(
            "the demo needs at least two lidars, the config has {}",
            sim.lidar.len()
        )));
    }
    sim.validate()?;
    let mut folder = OutputFolder::claim(out, "demo", force, &[])?;
    let start = Instant::now();
    progress.start("simulation", 0);
    let lidars_sim = simulate_into(sim, &mut folder, "sim/", &Default::default())?;
    let simulation_seconds = start.elapsed().as_secs_f64();
    progress.finish("simulation", simulation_seconds);
    let inputs: Vec<LidarInput> = lidars_sim
        .iter()
        .map(|l| LidarInput {
            name: l.name.clone(),
            source: LidarSource::Scans(l.scans.clone()),
        })
        .collect();
    let start = Instant::now();
    let rig = calibrate_rig(&inputs, None, config, progress)?;
    let calibration_seconds = start.elapsed().as_secs_f64();
    write_rig(&mut folder, &rig, config, &[])?;
    let start = Instant::now();
    let request = crate::evaluate::EvaluateRequest {
        run: out.to_path_buf(),
        candidates: vec![crate::evaluate::CandidateSpec {
            name: "truth".into(),
            spec: out.join("sim").join("truth.json").display().to_string(),
        }],
        moved: Vec::new(),
        sensitivity_about: None,
        params: None,
    };
    let evaluation = crate::evaluate::evaluate(crate::evaluate::check(&request)?, progress)?;
    crate::evaluate::write_evaluation(&mut folder, &evaluation, "evaluation/")?;
    let evaluation_seconds = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let report = crate::report::write_run_report(&mut folder)?;
    let report_seconds = start.elapsed().as_secs_f64();
    folder.finish()?;
    let lidars = lidars_sim
        .iter()
        .zip(&rig.tracks)
        .zip(&rig.timings)
        .map(|((l, t), (_, seconds))| figures_of(l, t, *seconds))
        .collect::<Result<Vec<_>, _>>()?;
    let checks = (1..lidars_sim.len())
        .map(|k| check(&lidars_sim[k], &lidars_sim[0], &rig, k))
        .collect();
    let pairwise_loop = pairwise_loop(&rig);
    Ok(DemoFigures {
        lidars,
        rig,
        checks,
        pairwise_loop,
        simulation_seconds,
        calibration_seconds,
        evaluation: evaluation.json,
        evaluation_seconds,
        report,
        report_seconds,
    })
}

/// Lidar `k` of the rig against its truth.
fn check(lidar: &SimLidar, reference: &SimLidar, rig: &RigCalibration, k: usize) -> LidarCheck {
    let r = &rig.results[k - 1];
    let estimate = r.parent_from_child().unwrap_or_else(Pose::identity);
    let pair = rig
        .pairwise
        .iter()
        .find(|p| p.i == 0 && p.j == k)
        .map(|p| &p.calibration);
    let basis = pair.map_or_else(
        || nalgebra::DMatrix::identity(6, 6),
        |p| p.solution.observability.observable_basis.clone(),
    );
    let truth = lidar.parent_from_lidar;
    let true_offset_s = lidar.clock_offset_s - reference.clock_offset_s;
    let e = se3::log(&(truth.inverse() * estimate));
    let mut v = nalgebra::SVector::<f64, 7>::zeros();
    v.fixed_rows_mut::<6>(0).copy_from(&e);
    v[6] = r.time_offset_s - true_offset_s;
    let c = nalgebra::SMatrix::<f64, 7, 7>::from_fn(|i, j| r.covariance_with_time[i][j]);
    let nees = c.cholesky().map_or(f64::NAN, |ch| v.dot(&ch.solve(&v)));
    LidarCheck {
        name: lidar.name.clone(),
        truth,
        true_offset_s,
        error: ExtrinsicError::of(&estimate, &truth, &basis),
        offset_error_s: r.time_offset_s - true_offset_s,
        nees,
    }
}

/// Loop error of the pairwise estimates of lidars 0, 1, 2.
fn pairwise_loop(rig: &RigCalibration) -> Option<(f64, f64)> {
    let l = crate::export::pairwise_loops(rig).into_iter().next()?;
    Some((l.rotation_deg.to_radians(), l.translation_m))
}
