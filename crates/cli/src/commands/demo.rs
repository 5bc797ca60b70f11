//! `lidarcal demo [--out DIR]`: a legged robot walks 60 s through a simulated mine tunnel with
//! two lidars (the second partly blocked by the robot's payload); odometry runs on each lidar's
//! scans, hand-eye calibrates the pair with the motion covariances (and, for comparison,
//! without), and the result is compared with the simulator's exact truth.

use super::progress::Bars;
use crate::summary::print_summary;
use anyhow::Result;
use clap::Args;
use lidarcal_pipeline::demo::{
    demo_config, run as run_demo, ExtrinsicError, DEFAULT_PAIR_INTERVAL_S,
};
use lidarcal_pipeline::result::to_result;
use lidarcal_pipeline::simulate::SimConfig;
use lidarcal_pipeline::{Progress, Silent};
use std::path::PathBuf;

/// Arguments of `lidarcal demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the simulated run and the results (default: a folder under the system temp
    /// dir).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Random seed of the world and the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Shortest time a hand-eye motion pair spans [s].
    #[arg(long, default_value_t = DEFAULT_PAIR_INTERVAL_S)]
    pub pair_interval: f64,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

fn describe(e: &ExtrinsicError, all_determined: bool) -> String {
    if all_determined {
        format!(
            "rotation {:.3} deg, translation {:.2} cm",
            e.rotation_rad.to_degrees(),
            e.translation_m * 100.0
        )
    } else {
        format!(
            "in the determined directions rotation {:.3} deg, translation {:.2} cm (full error {:.3} deg, {:.2} cm)",
            e.determined.0.to_degrees(),
            e.determined.1 * 100.0,
            e.rotation_rad.to_degrees(),
            e.translation_m * 100.0
        )
    }
}

/// Run the demo.
pub fn run(args: &DemoArgs) -> Result<()> {
    if !(args.pair_interval >= 0.0 && args.pair_interval.is_finite()) {
        anyhow::bail!(
            "--pair-interval (pairs.interval_s): must be a non-negative number of seconds, got {}",
            args.pair_interval
        );
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("lidarcal-demo"));
    let config = SimConfig {
        seed: args.seed,
        ..Default::default()
    };
    println!(
        "lidarcal demo: a legged robot walks {} s through a simulated mine tunnel with two lidars; \
         each lidar's odometry, then hand-eye calibration, checked against the exact truth (files in {})",
        config.duration_s,
        out.display()
    );
    let mut bars = Bars::new();
    let progress: &mut dyn Progress = if args.quiet { &mut Silent } else { &mut bars };
    let f = run_demo(&config, &demo_config(args.pair_interval), &out, progress)?;
    println!(
        "\n== simulation: {:.1} s of scans in {:.1} s",
        config.duration_s, f.simulation_seconds
    );
    println!("\n== odometry against the truth");
    for l in &f.lidars {
        println!(
            "  {:8} {:4.0}% of rays blocked by the robot; drift {:.2}% and {:.2} deg/100 m over {:.0} m \
             ({} segments of 5-40 m; end point {:.2}%); median motion std {:.2} mm, {:.4} deg; {:.1} s",
            l.name,
            100.0 * l.blocked_fraction,
            l.drift.translation_percent,
            l.drift.rotation_deg_per_100m,
            l.drift.path_length_m,
            l.drift.segments,
            l.drift.end_point_percent,
            1e3 * l.median_translation_std_m,
            l.median_rotation_std_rad.to_degrees(),
            l.seconds
        );
    }
    let (a, b) = (&f.frames.parent, &f.frames.child);
    println!(
        "\n== hand-eye with the motion covariances (pairs spanning >= {} s)",
        args.pair_interval
    );
    let result = to_result(
        &f.weighted.solution,
        &f.weighted.time,
        "mle",
        &f.weighted.diagnostics,
    );
    let path = out.join("result.json");
    lidarcal_io::result_json::write_result(&path, &result)?;
    super::print_warnings(&f.weighted.diagnostics);
    print_summary(
        &result,
        &f.weighted.solution,
        f.weighted.pairs,
        Some(&path),
        false,
        &f.weighted.time,
    );
    let t = f.truth.translation.vector;
    let all_w = f.weighted.solution.observability.unobservable.is_empty();
    let all_u = f.unweighted.solution.observability.unobservable.is_empty();
    println!(
        "\n== against the truth (translation [{:.4}, {:.4}, {:.4}] m)",
        t.x, t.y, t.z
    );
    println!(
        "  weighted by the covariances  {}",
        describe(&f.errors.0, all_w)
    );
    println!(
        "  unweighted                   {}",
        describe(&f.errors.1, all_u)
    );
    println!(
        "  median motion std: {b} {:.2} mm / {:.4} deg against {a} {:.2} mm / {:.4} deg",
        1e3 * f.lidars[1].median_translation_std_m,
        f.lidars[1].median_rotation_std_rad.to_degrees(),
        1e3 * f.lidars[0].median_translation_std_m,
        f.lidars[0].median_rotation_std_rad.to_degrees()
    );
    Ok(())
}
