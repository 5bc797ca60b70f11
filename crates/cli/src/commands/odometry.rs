//! `lidarcal odometry --scans DIR --out traj.tum [--cov-out traj.cov] [--config FILE] [--rate HZ]`

use super::progress::Bars;
use anyhow::Result;
use clap::Args;
use lidarcal_odometry::OdometryParams;
use lidarcal_pipeline::odometry::odometry_of_folder;
use lidarcal_pipeline::{Config, Progress, Silent};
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
    /// Odometry config (TOML): the odometry's keys at the top level, or a config tree with an
    /// [odometry] section; unknown keys are errors.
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
    super::check_output("--out", &args.out)?;
    if let Some(c) = &args.cov_out {
        super::check_output("--cov-out", c)?;
    }
    let params = match &args.config {
        Some(p) => Config::read_odometry(p)?,
        None => OdometryParams::default(),
    };
    let mut bars = Bars::new();
    let progress: &mut dyn Progress = if args.quiet { &mut Silent } else { &mut bars };
    // The library speaks of the scan rate; here it is a flag.
    let out = odometry_of_folder(&args.scans, args.rate, &params, progress).map_err(|e| {
        let text = e.to_string();
        if text.contains("scan rate") {
            anyhow::anyhow!("{text} (--rate HZ gives the scan rate)")
        } else {
            e.into()
        }
    })?;
    super::print_warnings(&out.diagnostics);
    lidarcal_io::write_tum(&args.out, &out.trajectory)?;
    if let Some(c) = &args.cov_out {
        lidarcal_io::covariance::write_covariances(c, &out.covariances)?;
    }
    eprintln!(
        "{} poses, {:.1} m travelled, written to {}",
        out.trajectory.len(),
        out.path_length_m(),
        args.out.display()
    );
    Ok(())
}
