//! `lidarcal odometry --scans DIR --out traj.tum [--cov-out traj.cov] [--config FILE] [--rate HZ]`

use crate::pipeline::odometry::{run as run_pipeline, OdometryConfig};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `lidarcal odometry`.
#[derive(Args, Debug)]
pub struct OdometryArgs {
    /// Folder of scans (.pcd, .ply or KITTI .bin), stamped by timestamps.txt, numeric names or --rate.
    #[arg(long)]
    pub scans: PathBuf,
    /// Output trajectory (TUM).
    #[arg(long)]
    pub out: PathBuf,
    /// Output motion covariances (the format `lidarcal handeye --cov-a` reads).
    #[arg(long)]
    pub cov_out: Option<PathBuf>,
    /// Odometry config (TOML); unknown keys are errors.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Scan rate when the folder has no times [Hz].
    #[arg(long)]
    pub rate: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Run the command.
pub fn run(args: &OdometryArgs) -> Result<()> {
    let config = match &args.config {
        Some(p) => OdometryConfig::read(p)?,
        None => OdometryConfig::default(),
    };
    let params = config.params()?;
    let out = run_pipeline(&args.scans, args.rate, params, !args.quiet)?;
    for w in &out.warnings {
        eprintln!("warning: {w}");
    }
    lidarcal_io::write_tum(&args.out, &out.trajectory)?;
    if let Some(c) = &args.cov_out {
        lidarcal_io::covariance::write_covariances(c, &out.covariances)?;
    }
    let path_len: f64 = out
        .trajectory
        .poses
        .windows(2)
        .map(|w| {
            (w[1].world_from_sensor.translation.vector - w[0].world_from_sensor.translation.vector)
                .norm()
        })
        .sum();
    eprintln!(
        "{} poses, {:.1} m travelled, written to {}",
        out.trajectory.len(),
        path_len,
        args.out.display()
    );
    Ok(())
}
