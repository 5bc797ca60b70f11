//! `lidarcal`: calibrate the lidars of a robot against each other. This binary parses flags,
//! calls the pipeline library (`lidarcal-pipeline`) and prints; it computes nothing itself.

mod commands;
mod summary;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// mimalloc keeps freed memory mapped and reuses it: each scan's and each bag message's
/// buffers (megabytes, allocated and freed at the scan rate) cost page faults with the
/// system allocator, which returns large blocks to the kernel on every free (measured: half
/// of the time of decoding a bag went to page faults).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use std::process::ExitCode;

/// `mi_option_purge_delay` in mimalloc's `mi_option_t` (v2 and v3 alike: index 15); the
/// bindings name only some of the options.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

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
    /// Simulate a robot with several lidars in a procedural tunnel, with exact truth.
    Simulate(Box<commands::simulate::SimulateArgs>),
    /// What a recording (ROS1 bag, MCAP, ROS2 db3 or bag folder) holds, and which topics
    /// lidarcal can use.
    Info(commands::info::InfoArgs),
    /// Run the whole calibration on a built-in simulated rig and compare with the truth.
    Demo(commands::demo::DemoArgs),
}

/// An error and its causes on one line, each cause shown once (a cause whose text the
/// message already holds is not repeated).
fn message(e: &anyhow::Error) -> String {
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

fn main() -> ExitCode {
    // A closed pipe (`lidarcal ... | head`) ends the program quietly, as for any Unix tool,
    // instead of a panic on the next print.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // Freed memory stays with the process (its peak is unchanged): by default mimalloc
    // returns it to the kernel 10 ms after a free, and the odometry, which frees a scan's
    // megabyte buffers at the scan rate, then spent 15% of its time in the kernel clearing the
    // pages it got back (`perf`: clear_page under mimalloc's fresh-page allocation).
    // SAFETY: sets an option of the allocator, which reads it when it next purges.
    unsafe {
        libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1);
    }
    let matches = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    let sub = |name: &str| {
        matches
            .subcommand_matches(name)
            .cloned()
            .unwrap_or_default()
    };
    let result = match cli.command {
        Command::Calibrate(args) => commands::calibrate::run(&args),
        Command::Handeye(args) => commands::handeye::run(&args, &sub("handeye")),
        Command::Odometry(args) => commands::odometry::run(&args),
        Command::Simulate(args) => commands::simulate::run(&args),
        Command::Snapshot(args) => commands::snapshot::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
        Command::Info(args) => commands::info::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}
