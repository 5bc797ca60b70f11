//! `lidarcal handeye --a A.tum --b B.tum [--cov-a A.cov] [--cov-b B.cov] [--method M] [--out result.json]`

use crate::pipeline::handeye::{run as run_pipeline, HandeyeInputs, SensorInput};
use crate::pipeline::result::to_result;
use crate::summary::print_summary;
use anyhow::{anyhow, Result};
use clap::Args;
use lidarcal_handeye::{HandEyeParams, Method};
use lidarcal_io::TrajectoryFormat;
use lidarcal_sync::{AssociationParams, StepErrors};
use std::path::PathBuf;

/// Arguments of `lidarcal handeye`.
#[derive(Args, Debug)]
pub struct HandeyeArgs {
    /// Trajectory of lidar a (the parent frame): TUM, KITTI, EuRoC CSV or t,x,y,z,qx,qy,qz,qw CSV.
    #[arg(long)]
    pub a: PathBuf,
    /// Trajectory of lidar b (the child frame).
    #[arg(long)]
    pub b: PathBuf,
    /// Motion covariances of a (`timestamp c11 ... c66`, x y z rx ry rz, right perturbation).
    #[arg(long)]
    pub cov_a: Option<PathBuf>,
    /// Motion covariances of b.
    #[arg(long)]
    pub cov_b: Option<PathBuf>,
    /// Solver: mle (default), tsai, park, daniilidis, shiu, horaud.
    #[arg(long, default_value = "mle")]
    pub method: String,
    /// Write result.json here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Trajectory format of both files (tum, kitti, euroc, csv); default: by extension and content.
    #[arg(long)]
    pub format: Option<String>,
    /// KITTI times file of a (one time in seconds per line).
    #[arg(long)]
    pub times_a: Option<PathBuf>,
    /// KITTI times file of b.
    #[arg(long)]
    pub times_b: Option<PathBuf>,
    /// A result.json whose pose holds the directions the motion cannot determine.
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// Nearest-stamp association tolerance [s].
    #[arg(long, default_value_t = 1e-3)]
    pub max_dt: f64,
    /// Largest gap between two poses of b that interpolation may bridge [s].
    #[arg(long, default_value_t = 0.25)]
    pub max_gap: f64,
    /// Pairs rotating less than this are not used by closed forms and consensus [deg].
    #[arg(long, default_value_t = 0.1)]
    pub min_rotation_deg: f64,
    /// Reject a pair whose motion translation standard deviation exceeds this [m].
    #[arg(long, default_value_t = 0.2)]
    pub max_translation_std: f64,
    /// Reject a pair whose motion rotation standard deviation exceeds this [deg].
    #[arg(long, default_value_t = 2.0)]
    pub max_rotation_std_deg: f64,
    /// Shortest time a motion pair spans [s]: with high-rate odometry, consecutive motions
    /// rotate too little to inform the extrinsic. One pair starts at every pose and ends at
    /// the first pose this long after it; 0 uses consecutive poses.
    #[arg(long, default_value_t = 0.0)]
    pub pair_interval: f64,
    /// How the odometry's step errors relate when a pair spans several steps: `map`
    /// (scan-to-map odometry such as `lidarcal odometry` or KISS-ICP: errors do not add up
    /// over short spans) or `steps` (scan-to-scan: covariances compound).
    #[arg(long, default_value = "map", value_parser = ["map", "steps"])]
    pub step_errors: String,
    /// Name of the parent frame in result.json.
    #[arg(long, default_value = "lidar_a")]
    pub parent_frame: String,
    /// Name of the child frame in result.json.
    #[arg(long, default_value = "lidar_b")]
    pub child_frame: String,
    /// Print result.json to stdout instead of the human summary.
    #[arg(long)]
    pub json: bool,
}

fn parse_format(name: &Option<String>) -> Result<Option<TrajectoryFormat>> {
    name.as_deref()
        .map(|n| {
            TrajectoryFormat::from_name(n).ok_or_else(|| {
                anyhow!(
                    "unknown --format '{n}': expected one of {}",
                    TrajectoryFormat::NAMES.join(", ")
                )
            })
        })
        .transpose()
}

/// Run the command.
pub fn run(args: &HandeyeArgs) -> Result<()> {
    let method = Method::from_name(&args.method).ok_or_else(|| {
        anyhow!(
            "unknown --method '{}': expected one of {}",
            args.method,
            Method::NAMES.join(", ")
        )
    })?;
    for (name, v) in [
        ("--max-dt", args.max_dt),
        ("--max-gap", args.max_gap),
        ("--max-translation-std", args.max_translation_std),
        ("--max-rotation-std-deg", args.max_rotation_std_deg),
    ] {
        if !(v > 0.0) {
            return Err(anyhow!("{name} must be positive, got {v}"));
        }
    }
    if !(args.pair_interval >= 0.0 && args.pair_interval.is_finite()) {
        return Err(anyhow!(
            "--pair-interval must be a non-negative number of seconds, got {}",
            args.pair_interval
        ));
    }
    if !(args.min_rotation_deg >= 0.0) {
        return Err(anyhow!(
            "--min-rotation-deg must be non-negative, got {}",
            args.min_rotation_deg
        ));
    }
    let format = parse_format(&args.format)?;
    let sensor =
        |trajectory: &PathBuf, times: &Option<PathBuf>, covariance: &Option<PathBuf>| SensorInput {
            trajectory: trajectory.clone(),
            format,
            times: times.clone(),
            covariance: covariance.clone(),
        };
    let inputs = HandeyeInputs {
        a: sensor(&args.a, &args.times_a, &args.cov_a),
        b: sensor(&args.b, &args.times_b, &args.cov_b),
        prior: args.prior.clone(),
        params: HandEyeParams {
            method,
            min_rotation_deg: args.min_rotation_deg,
            max_translation_std_m: args.max_translation_std,
            max_rotation_std_deg: args.max_rotation_std_deg,
            ..Default::default()
        },
        pair_interval_s: args.pair_interval,
        step_errors: if args.step_errors == "steps" {
            StepErrors::Independent
        } else {
            StepErrors::MapAnchored
        },
        association: AssociationParams {
            max_dt_s: args.max_dt,
            max_gap_s: args.max_gap,
            time_offset_s: 0.0,
        },
    };
    let out = run_pipeline(&inputs)?;
    for w in &out.warnings {
        eprintln!("warning: {w}");
    }
    let result = to_result(
        &out.solution,
        method.name(),
        &args.parent_frame,
        &args.child_frame,
    );
    if let Some(path) = &args.out {
        lidarcal_io::result_json::write_result(path, &result)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print_summary(
            &result,
            &out.solution,
            out.pairs,
            args.out.as_deref(),
            args.prior.is_some(),
        );
    }
    Ok(())
}
