//! `lidarcal simulate --out DIR [--config sim.toml] [--seed N] [--duration S] [--profile P]`

use anyhow::Result;
use clap::Args;
use lidarcal_pipeline::simulate::{run as run_pipeline, SimConfig};
use std::path::PathBuf;

/// Arguments of `lidarcal simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Simulation config (TOML); defaults: two VLP-16 on a legged robot, 60 s in a 120 m tunnel.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Random seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated time [s] (overrides the config).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Motion profile: legged, wheeled, handheld, figure8-ramp (overrides the config).
    #[arg(long)]
    pub profile: Option<String>,
}

/// Run the command.
pub fn run(args: &SimulateArgs) -> Result<()> {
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
    run_pipeline(&config, &args.out)?;
    eprintln!(
        "simulated {} s of {} lidars into {}",
        config.duration_s,
        config.lidar.len(),
        args.out.display()
    );
    Ok(())
}
