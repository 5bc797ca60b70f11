//! The `lidarcal` command line as a library: its flags ([`Cli`]) and one module per
//! subcommand. The binary (`main.rs`) parses, runs and prints; the fuzz target drives the
//! same parsing.

pub mod commands;
mod summary;

use clap::{Parser, Subcommand};

/// The command line: one subcommand and its flags.
#[derive(Parser)]
#[command(
    name = "lidarcal",
    version,
    about = "Calibrate the lidars of a robot against each other: extrinsic, clock offset, and how sure we are"
)]
pub struct Cli {
    #[command(subcommand)]
    /// The subcommand.
    pub command: Command,
}

/// Every subcommand.
#[derive(Subcommand)]
pub enum Command {
    /// Every lidar's extrinsic and clock offset from raw recordings (scan folders or
    /// trajectories), in one command.
    Calibrate(Box<commands::calibrate::CalibrateArgs>),
    /// Extrinsic calibration from two trajectories (hand-eye, AX = XB).
    Handeye(Box<commands::handeye::HandeyeArgs>),
    /// Per-lidar odometry over a folder of scans: a TUM trajectory and motion covariances.
    Odometry(Box<commands::odometry::OdometryArgs>),
    /// Extrinsics of a parked rig from one scan per lidar taken at the same time (lidars that
    /// see common surfaces), in one or more scenes; no guess needed.
    Snapshot(Box<commands::snapshot::SnapshotArgs>),
    /// Is a calibration right? A run's lidars judged against each other in local windows,
    /// for its result and any other calibration, each difference with a confidence; how
    /// sharply the data pin each component; the merged map (OctoMap .bt, PLY).
    Evaluate(Box<commands::evaluate::EvaluateArgs>),
    /// Simulate a robot with several lidars in a procedural tunnel, with exact truth.
    Simulate(Box<commands::simulate::SimulateArgs>),
    /// What a recording (ROS1 bag, MCAP, ROS2 db3 or bag folder) holds, and which topics
    /// lidarcal can use.
    Info(commands::info::InfoArgs),
    /// Run the whole calibration on a built-in simulated rig and compare with the truth.
    Demo(commands::demo::DemoArgs),
    /// The report of a run folder (calibrate, snapshot, evaluate, demo): one self-contained
    /// page, report.html, written into it.
    Report(commands::report::ReportArgs),
}

/// An error and its causes on one line, each cause shown once (a cause whose text the
/// message already holds is not repeated).
pub fn message(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.contains(&c) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&c);
    }
    text
}

/// Run a parsed command (`matches` are the parsed flags, for the flags that say whether they
/// were given).
pub fn run(cli: Cli, matches: &clap::ArgMatches) -> anyhow::Result<()> {
    let sub = |name: &str| {
        matches
            .subcommand_matches(name)
            .cloned()
            .unwrap_or_default()
    };
    match cli.command {
        Command::Calibrate(args) => commands::calibrate::run(&args),
        Command::Handeye(args) => commands::handeye::run(&args, &sub("handeye")),
        Command::Odometry(args) => commands::odometry::run(&args),
        Command::Simulate(args) => commands::simulate::run(&args),
        Command::Snapshot(args) => commands::snapshot::run(&args),
        Command::Evaluate(args) => commands::evaluate::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
        Command::Report(args) => commands::report::run(&args),
        Command::Info(args) => commands::info::run(&args),
    }
}
