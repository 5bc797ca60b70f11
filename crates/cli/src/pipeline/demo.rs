//! The demo run: simulate a two-lidar robot (exact truth), run odometry on each lidar, calibrate
//! the pair by hand-eye with and without the motion covariances, and measure everything against
//! the truth. `lidarcal demo` prints it; the opt-in seed sweep repeats it.

use crate::pipeline::handeye::{run as run_handeye, HandeyeInputs, HandeyeOutput, SensorInput};
use crate::pipeline::odometry::run as run_odometry;
use crate::pipeline::simulate::{run as run_simulation, SimConfig, SimLidar};
use anyhow::{bail, Context, Result};
use lidarcal_core::drift::{drift, Drift};
use lidarcal_core::{se3, Pose};
use lidarcal_io::covariance::write_covariances;
use lidarcal_odometry::OdometryParams;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What odometry achieved on one simulated lidar.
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
    /// Odometry trajectory and covariance files.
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
    pub fn of(output: &HandeyeOutput, truth: &Pose) -> Self {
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
pub struct DemoFigures {
    /// Per lidar.
    pub lidars: Vec<LidarFigures>,
    /// Hand-eye with the motion covariances.
    pub weighted: HandeyeOutput,
    /// Hand-eye with noise levels estimated from the residuals instead.
    pub unweighted: HandeyeOutput,
    /// Errors of the two against the truth.
    pub errors: (ExtrinsicError, ExtrinsicError),
    /// The true `first_from_second`.
    pub truth: Pose,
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

fn odometry_of(lidar: &SimLidar, out: &Path, progress: bool) -> Result<LidarFigures> {
    let start = Instant::now();
    let odo = run_odometry(&lidar.scans, None, underground_odometry(), progress)?;
    let seconds = start.elapsed().as_secs_f64();
    let tum = out.join(format!("odometry_{}.tum", lidar.name));
    let cov = out.join(format!("odometry_{}.cov", lidar.name));
    lidarcal_io::write_tum(&tum, &odo.trajectory)?;
    write_covariances(&cov, &odo.covariances)?;
    // Pair each estimated pose with the true one at its instant (stamps carry the clock
    // offset; odometry stamps a pose at its sweep's middle, between two true scan starts).
    let (mut reference, mut estimate) = (Vec::new(), Vec::new());
    let truth = &lidar.truth.poses;
    for p in &odo.trajectory.poses {
        let t = p.t_s - lidar.clock_offset_s;
        let k = truth.partition_point(|q| q.t_s <= t);
        if k == 0 || k >= truth.len() {
            continue;
        }
        let (q0, q1) = (&truth[k - 1], &truth[k]);
        let s = (t - q0.t_s) / (q1.t_s - q0.t_s);
        reference.push(se3::interpolate(
            &q0.world_from_sensor,
            &q1.world_from_sensor,
            s,
        ));
        estimate.push(p.world_from_sensor);
    }
    let Some(d) = drift(&reference, &estimate, &[5.0, 10.0, 20.0, 40.0], 5) else {
        bail!(
            "{}: the odometry covers too short a path to measure drift",
            lidar.name
        );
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
        files: (tum, cov),
        seconds,
    })
}

/// Simulate `config` under `out`, run odometry and hand-eye, and measure against the truth.
/// Hand-eye pairs span at least `pair_interval_s`.
pub fn run(
    config: &SimConfig,
    out: &Path,
    pair_interval_s: f64,
    progress: bool,
) -> Result<DemoFigures> {
    if config.lidar.len() < 2 {
        bail!(
            "the demo needs two lidars, the config has {}",
            config.lidar.len()
        );
    }
    let start = Instant::now();
    // The demo owns its `sim` folder: clear an earlier demo's (recognised by its truth.json).
    let sim_dir = out.join("sim");
    if sim_dir.join("truth.json").is_file() {
        std::fs::remove_dir_all(&sim_dir)
            .with_context(|| format!("removing the earlier demo run in {}", sim_dir.display()))?;
    }
    let sim = run_simulation(config, &sim_dir)?;
    let simulation_seconds = start.elapsed().as_secs_f64();
    if progress {
        eprintln!(
            "simulated {} s in {simulation_seconds:.1} s",
            config.duration_s
        );
    }
    let mut lidars = Vec::new();
    for l in &sim[..2] {
        let f = odometry_of(l, out, progress)?;
        if progress {
            eprintln!("odometry of {} in {:.1} s", l.name, f.seconds);
        }
        lidars.push(f);
    }
    let input = |f: &LidarFigures, weighted: bool| SensorInput {
        trajectory: f.files.0.clone(),
        format: None,
        times: None,
        covariance: weighted.then(|| f.files.1.clone()),
    };
    let inputs = |weighted: bool| HandeyeInputs {
        a: input(&lidars[0], weighted),
        b: input(&lidars[1], weighted),
        prior: None,
        params: Default::default(),
        association: Default::default(),
        pair_interval_s,
        step_errors: lidarcal_sync::StepErrors::MapAnchored,
    };
    let weighted = run_handeye(&inputs(true))?;
    let unweighted = run_handeye(&inputs(false))?;
    let truth = sim[1].parent_from_lidar;
    let errors = (
        ExtrinsicError::of(&weighted, &truth),
        ExtrinsicError::of(&unweighted, &truth),
    );
    Ok(DemoFigures {
        lidars,
        weighted,
        unweighted,
        errors,
        truth,
        simulation_seconds,
    })
}
