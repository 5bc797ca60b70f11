//! `lidarcal handeye --a A.tum --b B.tum [--cov-a A.cov] [--cov-b B.cov] [--method M] [--out result.json]`
//!
//! The flags map onto the config tree ([`lidarcal_pipeline::Config`]); their defaults are the
//! stages' own `Default`s. With `--config`, the file's values apply and a flag given on the
//! command line overrides them.

use crate::summary::print_summary;
use anyhow::{anyhow, Result};
use clap::parser::ValueSource;
use clap::{ArgMatches, Args};
use lidarcal_core::FramePair;
use lidarcal_handeye::{HandEyeParams, Method};
use lidarcal_io::TrajectoryFormat;
use lidarcal_pipeline::calibrate::{calibrate_pair, read_prior, TrackFiles};
use lidarcal_pipeline::result::to_result;
use lidarcal_pipeline::{Config, Diagnostics, PipelineError};
use lidarcal_sync::{
    AssociationParams, AutoSeconds, Matching, PairInterval, PairParams, StepErrors,
};
use std::path::PathBuf;

fn handeye_default() -> HandEyeParams {
    HandEyeParams::default()
}
fn association_default() -> AssociationParams {
    AssociationParams::default()
}
fn pairs_default() -> PairParams {
    PairParams::default()
}

/// Arguments of `lidarcal handeye`.
#[derive(Args, Debug)]
pub struct HandeyeArgs {
    /// Trajectory of lidar a (the parent frame): TUM, KITTI, EuRoC CSV or t,x,y,z,qx,qy,qz,qw CSV,
    /// or a pose topic of a recording, BAG:/topic (Odometry, PoseStamped, PoseWithCovarianceStamped).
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
    /// Config tree (TOML: [association], [pairs], [handeye] sections); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Solver: mle, tsai, park, daniilidis, shiu, horaud.
    #[arg(long, default_value_t = handeye_default().method.name().to_string())]
    pub method: String,
    /// Write result.json here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace --out if it exists.
    #[arg(long)]
    pub force: bool,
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
    /// How b's pose at each of a's stamps is found: `interpolate` (SE(3) between b's poses
    /// around it, across gaps up to --max-gap) or `nearest` (b's nearest pose within
    /// --max-dt, as it is) (association.matching).
    #[arg(long = "match", default_value_t = association_default().matching.name().to_string(), value_parser = Matching::NAMES)]
    pub matching: String,
    /// Tolerance of `--match nearest` [s], or `auto`: a hundredth of b's sample period (1 ms
    /// at 10 Hz) (association.max_dt_s); the default matching interpolates and ignores it.
    #[arg(long, default_value_t = association_default().max_dt_s, value_parser = AutoSeconds::parse)]
    pub max_dt: AutoSeconds,
    /// Largest gap between two poses of b that interpolation may bridge [s], or `auto`: 2.5 of
    /// b's sample periods (0.25 s at 10 Hz, one pose missed) (association.max_gap_s).
    #[arg(long, default_value_t = association_default().max_gap_s, value_parser = AutoSeconds::parse)]
    pub max_gap: AutoSeconds,
    /// Fix b's clock offset at this value instead of estimating it [s]: b's stamp t was taken
    /// at t - S on a's clock (association.time_offset_s, with time.estimate = false).
    #[arg(long, allow_hyphen_values = true)]
    pub time_offset: Option<f64>,
    /// Search the clock offset only within +- S of association.time_offset_s [s]
    /// (time.max_offset_s); default: every offset at which the recordings overlap.
    #[arg(long)]
    pub max_offset: Option<f64>,
    /// Pairs rotating less than this are not used by closed forms and consensus [deg]
    /// (handeye.min_rotation_deg).
    #[arg(long, default_value_t = handeye_default().min_rotation_deg)]
    pub min_rotation_deg: f64,
    /// Reject a pair whose motion translation standard deviation exceeds this [m]
    /// (handeye.max_translation_std_m).
    #[arg(long, default_value_t = handeye_default().max_translation_std_m)]
    pub max_translation_std: f64,
    /// Reject a pair whose motion rotation standard deviation exceeds this [deg]
    /// (handeye.max_rotation_std_deg).
    #[arg(long, default_value_t = handeye_default().max_rotation_std_deg)]
    pub max_rotation_std_deg: f64,
    /// Shortest time a motion pair spans [s]: with high-rate odometry, consecutive motions
    /// rotate too little to inform the extrinsic. One pair starts at every pose and ends at
    /// the first pose this long after it; 0 uses consecutive poses; `auto` (the default)
    /// chooses the shortest span over which a turns by a median 20 deg, at most 5 s and a 20th
    /// of the recording, and prints it (pairs.interval_s).
    #[arg(long, default_value_t = pairs_default().interval_s, value_parser = PairInterval::parse)]
    pub pair_interval: PairInterval,
    /// How the odometry's step errors relate when a pair spans several steps: `map`
    /// (scan-to-map odometry such as `lidarcal odometry` or KISS-ICP: errors do not add up
    /// over short spans) or `steps` (scan-to-scan: covariances compound) (pairs.step_errors).
    #[arg(long, default_value_t = pairs_default().step_errors.name().to_string(), value_parser = StepErrors::NAMES)]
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

/// The flags that set a parameter of the tree: (argument id, flag, parameter path).
const FLAGS: [(&str, &str, &str); 11] = [
    ("time_offset", "--time-offset", "association.time_offset_s"),
    ("max_offset", "--max-offset", "time.max_offset_s"),
    ("matching", "--match", "association.matching"),
    ("method", "--method", "handeye.method"),
    ("max_dt", "--max-dt", "association.max_dt_s"),
    ("max_gap", "--max-gap", "association.max_gap_s"),
    (
        "min_rotation_deg",
        "--min-rotation-deg",
        "handeye.min_rotation_deg",
    ),
    (
        "max_translation_std",
        "--max-translation-std",
        "handeye.max_translation_std_m",
    ),
    (
        "max_rotation_std_deg",
        "--max-rotation-std-deg",
        "handeye.max_rotation_std_deg",
    ),
    ("pair_interval", "--pair-interval", "pairs.interval_s"),
    ("step_errors", "--step-errors", "pairs.step_errors"),
];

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

/// The config tree: the file's (or the defaults), with every flag given on the command line
/// (or, without a file, every flag) applied.
fn config_of(args: &HandeyeArgs, matches: &ArgMatches) -> Result<Config> {
    let mut config = match &args.config {
        Some(path) => Config::read(path)?,
        None => Config::default(),
    };
    let given = |id: &str| {
        args.config.is_none() || matches.value_source(id) == Some(ValueSource::CommandLine)
    };
    if given("method") {
        config.handeye.method = Method::from_name(&args.method).ok_or_else(|| {
            anyhow!(
                "unknown --method '{}': expected one of {}",
                args.method,
                Method::NAMES.join(", ")
            )
        })?;
    }
    let h = &mut config.handeye;
    for (id, field, value) in [
        (
            "min_rotation_deg",
            &mut h.min_rotation_deg,
            args.min_rotation_deg,
        ),
        (
            "max_translation_std",
            &mut h.max_translation_std_m,
            args.max_translation_std,
        ),
        (
            "max_rotation_std_deg",
            &mut h.max_rotation_std_deg,
            args.max_rotation_std_deg,
        ),
    ] {
        if given(id) {
            *field = value;
        }
    }
    for (id, field, value) in [
        ("max_dt", &mut config.association.max_dt_s, args.max_dt),
        ("max_gap", &mut config.association.max_gap_s, args.max_gap),
    ] {
        if given(id) {
            *field = value;
        }
    }
    if given("pair_interval") {
        config.pairs.interval_s = args.pair_interval;
    }
    if let Some(d) = args.time_offset {
        config.association.time_offset_s = d;
        config.time.estimate = false;
    }
    if let Some(m) = args.max_offset {
        config.time.max_offset_s = Some(m);
    }
    if given("matching") {
        config.association.matching = Matching::from_name(&args.matching)
            .ok_or_else(|| anyhow!("unknown --match '{}'", args.matching))?;
    }
    if given("step_errors") {
        config.pairs.step_errors = StepErrors::from_name(&args.step_errors)
            .ok_or_else(|| anyhow!("unknown --step-errors '{}'", args.step_errors))?;
    }
    if let Err(e) = config.validate() {
        return Err(name_the_flag(e));
    }
    Ok(config)
}

/// A parameter error from a value a flag set, told with the flag's name.
fn name_the_flag(e: PipelineError) -> anyhow::Error {
    if let PipelineError::Param(p) = &e {
        if let Some((_, flag, _)) = FLAGS.iter().find(|f| f.2 == p.field) {
            return anyhow!("{flag} ({}): {}", p.field, p.message);
        }
    }
    e.into()
}

/// Run the command.
pub fn run(args: &HandeyeArgs, matches: &ArgMatches) -> Result<()> {
    lidarcal_core::check_name(&args.parent_frame)?;
    lidarcal_core::check_name(&args.child_frame)?;
    if let Some(out) = &args.out {
        let read: Vec<PathBuf> = [
            Some(&args.a),
            Some(&args.b),
            args.cov_a.as_ref(),
            args.cov_b.as_ref(),
            args.times_a.as_ref(),
            args.times_b.as_ref(),
            args.config.as_ref(),
        ]
        .into_iter()
        .flatten()
        .cloned()
        .collect();
        lidarcal_pipeline::output::check_output_file("--out", out, args.force, &read)?;
    }
    let config = config_of(args, matches)?;
    let format = parse_format(&args.format)?;
    let files =
        |trajectory: &PathBuf, times: &Option<PathBuf>, covariance: &Option<PathBuf>| TrackFiles {
            trajectory: trajectory.clone(),
            format,
            times: times.clone(),
            covariance: covariance.clone(),
        };
    let mut diagnostics = Diagnostics::default();
    let a = files(&args.a, &args.times_a, &args.cov_a).read(&mut diagnostics)?;
    let b = files(&args.b, &args.times_b, &args.cov_b).read(&mut diagnostics)?;
    let prior = args.prior.as_deref().map(read_prior).transpose()?;
    let frames = FramePair::new(&args.parent_frame, &args.child_frame);
    let out = calibrate_pair(&a, &b, &frames, prior.as_ref(), &config).map_err(|e| {
        // What the readers skipped or fixed may be why it failed: said before the error.
        super::print_warnings(&diagnostics);
        let text = e.to_string();
        if text.contains("give the times file") {
            anyhow!("{text} (--times-a / --times-b)")
        } else {
            e.into()
        }
    })?;
    diagnostics.append(out.diagnostics.clone());
    super::print_warnings(&diagnostics);
    let mut result = to_result(
        &out.solution,
        &out.time,
        config.handeye.method.name(),
        &diagnostics,
    );
    result.pair_interval_s = Some(out.pair_interval.seconds);
    if let Some(field) = result.non_finite_field() {
        anyhow::bail!(
            "the estimate is not finite ({field}): {} or {} (or their covariances) hold values that swamp the solve; check them for absurd poses",
            args.a.display(),
            args.b.display()
        );
    }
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
            &out.time,
        );
        if let Some(why) = &out.pair_interval.reason {
            println!("  pair interval     {why}");
        }
    }
    Ok(())
}
