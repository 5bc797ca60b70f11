//! `lidarcal simulate --out DIR [--config sim.toml] [--seed N] [--duration S] [--profile P]
//! [--world W] [--bag FILE] [--mcap FILE]`

use anyhow::Result;
use clap::Args;
use lidarcal_pipeline::simulate::{run_with, Recordings, SimConfig};
use std::path::PathBuf;

/// Arguments of `lidarcal simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Output folder: new, empty, or an earlier run's (refused unless --force).
    #[arg(long, required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    /// Print the default simulation config (every field; a config may give any subset) and
    /// exit.
    #[arg(long)]
    pub print_config: bool,
    /// Into a folder holding an earlier run's outputs: remove those (only the files its
    /// manifest lists) first; replace a --bag or --mcap file that exists.
    #[arg(long)]
    pub force: bool,
    /// Simulation config (TOML); defaults: the demo's rig (two VLP-16 and an OS1-64, clocks +37 ms and -120 ms) on a legged robot, 60 s in a tunnel fitted to the run.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Random seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated time [s] (overrides the config).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Motion profile: legged, wheeled, handheld, figure8-ramp, parked, straight (overrides the config).
    #[arg(long)]
    pub profile: Option<String>,
    /// World: tunnel (a mine drift) or hall (a flat-floored hall) (overrides the config).
    #[arg(long, value_parser = ["tunnel", "hall"])]
    pub world: Option<String>,
    /// Also write the run as a ROS1 bag: /NAME/points (sensor_msgs/PointCloud2) per lidar
    /// and /tf_static with the true extrinsics.
    #[arg(long, value_name = "FILE")]
    pub bag: Option<PathBuf>,
    /// Also write the run as MCAP (ROS2 CDR), the same topics.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
}

/// Run the command.
pub fn run(args: &SimulateArgs) -> Result<()> {
    if args.print_config {
        print!(
            "# lidarcal simulate's config with its defaults: the demo's rig. A config may give any\n# subset; without [[lidar]] tables the demo's lidars, without [[body]] tables no body.\n{}",
            toml::to_string(&SimConfig::default())?
        );
        return Ok(());
    }
    let out = args
        .out
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
    let mut config = match &args.config {
        Some(p) => SimConfig::read(p)?,
        None => SimConfig::default(),
    };
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(d) = args.duration {
        config.duration_s = d;
    }
    if let Some(p) = &args.profile {
        config.profile = p.clone();
    }
    if let Some(w) = &args.world {
        config.world = w.clone();
    }
    let recordings = Recordings {
        ros1: args.bag.clone(),
        mcap: args.mcap.clone(),
    };
    run_with(&config, out, &recordings, args.force)?;
    eprintln!(
        "simulated {} s of {} lidars into {}",
        config.duration_s,
        config.lidar.len(),
        out.display()
    );
    Ok(())
}
