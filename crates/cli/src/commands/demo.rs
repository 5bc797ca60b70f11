//! `lidarcal demo [--out DIR]`: two trajectories of a rigid pair with a known extrinsic, from
//! built-in smooth 6-DoF motion with realistic per-motion noise (0.1 deg, 5 mm, like lidar
//! odometry at 5 Hz), written as TUM files with covariances, calibrated through the same
//! pipeline as `lidarcal handeye`, and compared with the truth. Then the same rig driven like a
//! ground vehicle (planar), to show the verdict on what the motion cannot determine.

use crate::pipeline::handeye::{run as run_pipeline, HandeyeInputs, SensorInput};
use crate::pipeline::result::to_result;
use crate::summary::print_summary;
use anyhow::{Context, Result};
use clap::Args;
use lidarcal_core::{se3, Pose};
use lidarcal_io::covariance::{write_covariances, StampedCovariance};
use lidarcal_io::write_tum;
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, HandEyeCase, MotionProfile};
use std::path::{Path, PathBuf};

/// Arguments of `lidarcal demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the simulated files and results (default: a folder under the system temp dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Random seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn write_case(dir: &Path, case: &HandEyeCase) -> Result<(SensorInput, SensorInput)> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut inputs = Vec::new();
    for (name, traj, pick) in [("a", &case.a, 0usize), ("b", &case.b, 1)] {
        let tum = dir.join(format!("lidar_{name}.tum"));
        let cov = dir.join(format!("lidar_{name}.cov"));
        write_tum(&tum, traj)?;
        let rows: Vec<StampedCovariance> = case
            .pairs
            .iter()
            .map(|p| StampedCovariance {
                t_s: p.t1_s,
                covariance: if pick == 0 {
                    p.a_covariance
                } else {
                    p.b_covariance
                }
                .unwrap_or_default(),
            })
            .collect();
        write_covariances(&cov, &rows)?;
        inputs.push(SensorInput {
            trajectory: tum,
            format: None,
            times: None,
            covariance: Some(cov),
        });
    }
    let b = inputs.pop().unwrap_or_else(|| unreachable!());
    let a = inputs.pop().unwrap_or_else(|| unreachable!());
    Ok((a, b))
}

fn report_error(truth: &Pose, est: &Pose) -> (f64, f64) {
    let e = se3::log(&(truth.inverse() * est));
    (
        e.fixed_rows::<3>(3).norm().to_degrees(),
        (est.translation.vector - truth.translation.vector).norm() * 1e3,
    )
}

fn run_one(label: &str, dir: &Path, profile: MotionProfile, seed: u64) -> Result<()> {
    let params = CaseParams {
        seed,
        ..Default::default()
    };
    let traj = smooth_trajectory(profile, 300, 5.0, 1000.0);
    let case = make_case(&traj, &params);
    let (a, b) = write_case(dir, &case)?;
    println!(
        "\n== {label}: {} poses at 5 Hz per lidar, noise 0.1 deg / 5 mm per motion, files in {}",
        traj.len(),
        dir.display()
    );
    let inputs = HandeyeInputs {
        a,
        b,
        prior: None,
        params: Default::default(),
        association: Default::default(),
        pair_interval_s: 0.0,
    };
    let out = run_pipeline(&inputs)?;
    let result = to_result(&out.solution, "mle", "lidar_a", "lidar_b");
    let path = dir.join("result.json");
    lidarcal_io::result_json::write_result(&path, &result)?;
    print_summary(&result, &out.solution, out.pairs, Some(&path), false);
    let (er, et) = report_error(&params.a_from_b, &out.solution.a_from_b);
    let t = params.a_from_b.translation.vector;
    println!(
        "  truth             translation [{:.4}, {:.4}, {:.4}] m",
        t.x, t.y, t.z
    );
    if out.solution.observability.unobservable.is_empty() {
        println!("  error vs truth    rotation {er:.4} deg, translation {et:.2} mm");
    } else {
        let basis = &out.solution.observability.observable_basis;
        let e = se3::log(&(params.a_from_b.inverse() * out.solution.a_from_b));
        let proj = basis * (basis.transpose() * nalgebra::DVector::from_column_slice(e.as_slice()));
        let (pr, pt) = (
            proj.rows(3, 3).norm().to_degrees(),
            proj.rows(0, 3).norm() * 1e3,
        );
        println!("  error vs truth    in the determined directions: rotation {pr:.4} deg, translation {pt:.2} mm (full error {er:.3} deg, {et:.1} mm, all of it in the undetermined direction)");
    }
    Ok(())
}

/// Run the demo.
pub fn run(args: &DemoArgs) -> Result<()> {
    let root = args
        .out
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("lidarcal-demo"));
    println!("lidarcal demo: a rigid pair of lidars with a known extrinsic, calibrated from motion alone");
    run_one(
        "6-DoF motion (hand-held)",
        &root.join("handheld"),
        MotionProfile::Smooth6Dof,
        args.seed,
    )?;
    run_one(
        "planar motion (ground vehicle)",
        &root.join("planar"),
        MotionProfile::Planar,
        args.seed,
    )?;
    Ok(())
}
