//! `lidarcal demo [--out DIR]`: a legged robot walks 60 s through a simulated mine tunnel with
//! three lidars (two VLP-16s, one partly blocked by the robot's payload, and an OS1-64), whose
//! clocks run +37 ms and -120 ms against the first; `calibrate` runs on the scan folders
//! (odometry, time alignment, hand-eye of every pair, the joint estimate), and every extrinsic
//! and clock offset is compared with the simulator's exact truth.

use super::progress::Bars;
use anyhow::Result;
use clap::Args;
use lidarcal_pipeline::demo::{demo_config, run as run_demo};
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
    /// Into a folder (--out) holding an earlier run's outputs: remove those (only the files
    /// its manifest lists) first. The default folder is always reused this way.
    #[arg(long)]
    pub force: bool,
    /// Random seed of the world and the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Shortest time a hand-eye motion pair spans [s] (default: chosen from the data, as
    /// `calibrate` does).
    #[arg(long)]
    pub pair_interval: Option<f64>,
    /// Knock lidar_c's mount by 1 degree halfway through the walk: the calibration finds the
    /// change, when and how far, and its result is the mount after it.
    #[arg(long)]
    pub shift: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// The demo's own folder in the system temp dir, reused from run to run (its manifest names
/// what it may replace). A folder of that name lidarcal did not write (an older version's,
/// without a manifest, or another program's) is left alone: a new one beside it is used.
fn default_folder() -> PathBuf {
    let dir = std::env::temp_dir().join("lidarcal-demo");
    let foreign = !dir.join(lidarcal_pipeline::output::MANIFEST).exists()
        && std::fs::read_dir(&dir).is_ok_and(|mut e| e.next().is_some());
    if foreign {
        let other = std::env::temp_dir().join(format!("lidarcal-demo-{}", std::process::id()));
        eprintln!(
            "note: {} holds files lidarcal did not list; this run uses {}",
            dir.display(),
            other.display()
        );
        return other;
    }
    dir
}

/// Run the demo.
pub fn run(args: &DemoArgs) -> Result<()> {
    if let Some(s) = args.pair_interval.filter(|s| !(*s >= 0.0 && s.is_finite())) {
        anyhow::bail!(
            "--pair-interval (pairs.interval_s): must be a non-negative number of seconds, got {s}"
        );
    }
    let (out, force) = match &args.out {
        Some(out) => (out.clone(), args.force),
        None => (default_folder(), true),
    };
    let mut config = SimConfig {
        seed: args.seed,
        ..Default::default()
    };
    if args.shift {
        lidarcal_pipeline::demo::knock(&mut config);
        println!(
            "lidarcal demo --shift: lidar_c's mount is knocked by {:.1} deg at {:.0} s",
            lidarcal_pipeline::demo::KNOCK_DEG,
            0.5 * config.duration_s
        );
    }
    let models: Vec<String> = config
        .lidar
        .iter()
        .map(|l| {
            format!(
                "{} ({}, clock {:+.0} ms)",
                l.name,
                l.model,
                1e3 * l.clock_offset_s
            )
        })
        .collect();
    println!(
        "lidarcal demo: a legged robot walks {} s through a simulated mine tunnel with {} lidars, {}; \
         `calibrate` on their scans (odometry, time alignment, hand-eye, joint estimate), checked against the exact truth (files in {})",
        config.duration_s,
        config.lidar.len(),
        models.join(", "),
        out.display()
    );
    let mut bars = Bars::new();
    let progress: &mut dyn Progress = if args.quiet { &mut Silent } else { &mut bars };
    let f = run_demo(
        &config,
        &demo_config(args.pair_interval),
        &out,
        force,
        progress,
    )?;
    super::print_warnings(&f.rig.diagnostics);
    println!(
        "\n== simulation: {:.1} s of scans in {:.1} s; calibration in {:.1} s",
        config.duration_s, f.simulation_seconds, f.calibration_seconds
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
    let pairs = match args.pair_interval {
        Some(s) => format!("pairs spanning >= {s} s"),
        None => "pair spans chosen from the data".into(),
    };
    println!(
        "\n== every lidar in {} ({pairs}{}) against the truth",
        f.rig.names[0],
        if f.rig.joint.is_some() {
            "; joint estimate over every pair"
        } else {
            ""
        }
    );
    for (c, r) in f.checks.iter().zip(&f.rig.results) {
        let t = r.translation_m;
        let e = r.rotation_rpy_deg;
        println!(
            "  {:8} translation [{:.4}, {:.4}, {:.4}] m, rpy [{:.3}, {:.3}, {:.3}] deg, clock offset {:+.3} ± {:.3} ms",
            c.name,
            t[0],
            t[1],
            t[2],
            e[0],
            e[1],
            e[2],
            1e3 * r.time_offset_s,
            1e3 * r.time_offset_std_s
        );
        let undetermined: Vec<&str> = r
            .observability
            .unobservable
            .iter()
            .map(|d| d.label.as_str())
            .collect();
        let errors = if undetermined.is_empty() {
            format!(
                "rotation {:.3} deg, translation {:.2} cm",
                c.error.rotation_rad.to_degrees(),
                100.0 * c.error.translation_m
            )
        } else {
            format!(
                "in the determined directions rotation {:.3} deg, translation {:.2} cm (not determined: {})",
                c.error.determined.0.to_degrees(),
                100.0 * c.error.determined.1,
                undetermined.join(", ")
            )
        };
        println!(
            "           error {errors}; clock offset {:+.3} ms (truth {:+.1} ms); NEES {:.1} (7 dimensions)",
            1e3 * c.offset_error_s,
            1e3 * c.true_offset_s,
            c.nees
        );
        if let Some(text) = super::calibrate::mount_text(&f.rig, r) {
            println!("           mount {text}");
        }
    }
    if let Some((rot, trans)) = f.pairwise_loop {
        println!(
            "  loop {} -> {} -> {} of the pairwise estimates: {:.3} deg, {:.2} cm (the joint estimate closes it exactly)",
            f.rig.names[0],
            f.rig.names[1],
            f.rig.names[2],
            rot.to_degrees(),
            100.0 * trans
        );
    }
    println!(
        "\n== evaluate: every lidar against the others in {} windows, the truth among the candidates ({:.1} s)",
        f.evaluation.windows, f.evaluation_seconds
    );
    for l in f.evaluation.lidars.values() {
        for v in &l.verdicts {
            println!("  {v}");
        }
    }
    println!("\n  written: results.json, extrinsics.yaml, *.urdf.xml, static_transforms.sh, trajectories and covariances in {}; evaluation/ (evaluation.json, sensitivity.csv, map.bt, map.ply, pictures)", out.display());
    println!(
        "\n== the report ({:.1} s): open it in a browser\n  {}",
        f.report_seconds,
        f.report.display()
    );
    Ok(())
}
