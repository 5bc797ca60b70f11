//! `lidarcal odometry --scans DIR --out traj.tum [--cov-out traj.cov] [--config FILE] [--rate HZ]`

use super::progress::Bars;
use anyhow::Result;
use clap::Args;
use lidarcal_odometry::OdometryParams;
use lidarcal_pipeline::odometry::{odometry_of_folder, odometry_of_recording, OdometryOutput};
use lidarcal_pipeline::output::{check_output_file, resolved};
use lidarcal_pipeline::recording::StampSource;
use lidarcal_pipeline::{Config, Progress, Silent};
use std::path::PathBuf;

/// Arguments of `lidarcal odometry`.
#[derive(Args, Debug)]
pub struct OdometryArgs {
    /// Folder of scans (.pcd, .ply or KITTI .bin), stamped by timestamps.txt, numeric names or
    /// --rate; or a topic of point clouds in a recording, BAG:/topic (ROS1 .bag, .mcap, .db3
    /// or a ROS2 bag folder).
    #[arg(long)]
    pub scans: PathBuf,
    /// Which stamp a bag message carries: its header's (the driver's) or when it was recorded.
    #[arg(long, value_enum, default_value_t = Stamp::Header)]
    pub stamp: Stamp,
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
    /// Replace --out and --cov-out if they exist.
    #[arg(long)]
    pub force: bool,
    /// Scan rate when the folder has no times [Hz].
    #[arg(long)]
    pub rate: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Run the command.
pub fn run(args: &OdometryArgs) -> Result<()> {
    let spec = args.scans.to_string_lossy();
    let recording = lidarcal_pipeline::recording::split_source(&spec);
    let mut read = vec![recording
        .as_ref()
        .map_or_else(|| args.scans.clone(), |(bag, _)| bag.clone())];
    read.extend(args.config.iter().cloned());
    check_output_file("--out", &args.out, args.force, &read)?;
    if let Some(c) = &args.cov_out {
        check_output_file("--cov-out", c, args.force, &read)?;
        if resolved(c) == resolved(&args.out) {
            anyhow::bail!("--cov-out {}: the same file as --out", c.display());
        }
    }
    let params = match &args.config {
        Some(p) => Config::read_odometry(p)?,
        None => OdometryParams::default(),
    };
    let mut bars = Bars::new();
    let progress: &mut dyn Progress = if args.quiet { &mut Silent } else { &mut bars };
    if let Some((bag, topic)) = recording {
        let out = odometry_of_recording(&bag, &topic, args.stamp.into(), &params, progress)?;
        return finish(args, out);
    }
    // The library speaks of the scan rate; here it is a flag.
    let out = odometry_of_folder(&args.scans, args.rate, &params, progress).map_err(|e| {
        let text = e.to_string();
        if text.contains("scan rate") {
            anyhow::anyhow!("{text} (--rate HZ gives the scan rate)")
        } else {
            e.into()
        }
    })?;
    finish(args, out)
}

fn finish(args: &OdometryArgs, out: OdometryOutput) -> Result<()> {
    if let Some(line) = lidarcal_pipeline::odometry::describe_fit(&out) {
        eprintln!("{line}");
    }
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

/// Which stamp a recorded message is taken at.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stamp {
    /// The message's header.stamp.
    Header,
    /// The time the recorder received it.
    Receive,
}

impl From<Stamp> for StampSource {
    fn from(s: Stamp) -> Self {
        match s {
            Stamp::Header => StampSource::Header,
            Stamp::Receive => StampSource::Receive,
        }
    }
}
