//! `lidarcal`: calibrate the lidars of a robot against each other.

mod commands;
mod pipeline;
mod summary;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "lidarcal",
    version,
    about = "Calibrate the lidars of a robot against each other: extrinsic, clock offset, and how sure we are"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Extrinsic calibration from two trajectories (hand-eye, AX = XB).
    Handeye(Box<commands::handeye::HandeyeArgs>),
    /// Per-lidar odometry over a folder of scans: a TUM trajectory and motion covariances.
    Odometry(Box<commands::odometry::OdometryArgs>),
    /// Simulate a robot with several lidars in a procedural tunnel, with exact truth.
    Simulate(Box<commands::simulate::SimulateArgs>),
    /// Run the whole calibration on a built-in simulated rig and compare with the truth.
    Demo(commands::demo::DemoArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Handeye(args) => commands::handeye::run(&args),
        Command::Odometry(args) => commands::odometry::run(&args),
        Command::Simulate(args) => commands::simulate::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
