//! `lidarcal evaluate --run DIR [--candidate NAME=FILE]... [--lidar NAME=PATH]... [--out DIR]`
//!
//! Is a calibration right? The run's lidars judged against each other in local windows, for
//! the run's own result (`final`), its motion's estimate (`motion`), its map's (`map`) and
//! any other calibration a user has, each difference with a confidence; each metric's curve
//! along each axis; the merged map as OctoMap's `.bt` and a PLY. The pipeline's
//! [`evaluate`] does the work; this prints it.

use super::progress::Bars;
use anyhow::{anyhow, Result};
use clap::Args;
use lidarcal_pipeline::evaluate::{
    check, evaluate, write_evaluation, CandidateSpec, EvaluateRequest, EvaluationJson,
};
use lidarcal_pipeline::output::OutputFolder;
use lidarcal_pipeline::{Progress, Silent};
use std::path::PathBuf;

/// Arguments of `lidarcal evaluate`.
#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// The run folder: what `lidarcal calibrate` or `lidarcal snapshot` wrote.
    #[arg(long, value_name = "DIR")]
    pub run: PathBuf,
    /// A calibration to compare: NAME=FILE, FILE any JSON or YAML holding objects with
    /// parent_frame, child_frame, translation_m and rotation_xyzw (results.json, result.json,
    /// a simulator's truth.json, extrinsics.yaml, a hand-written file), a URDF, or
    /// RECORDING:/tf_static. Repeat for more. Built in: final, motion, map.
    #[arg(long = "candidate", value_name = "NAME=FILE")]
    pub candidates: Vec<String>,
    /// A lidar whose input has moved since the run: NAME=PATH (its folder or recording).
    #[arg(long = "lidar", value_name = "NAME=PATH")]
    pub lidars: Vec<String>,
    /// The candidate the sensitivity curves are taken about.
    #[arg(long, value_name = "NAME", default_value = "final")]
    pub sensitivity_about: String,
    /// Config tree (TOML): its `[evaluate]` section (windows, voxels, the octree's model; the
    /// other sections are the run's own).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder (default: the run folder's name with `-evaluation`): new, empty, or an
    /// earlier evaluation's (refused unless --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Into a folder holding an earlier run's outputs: remove those (only the files its
    /// manifest lists) first.
    #[arg(long)]
    pub force: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

fn pair(flag: &str, s: &str) -> Result<(String, String)> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("{flag} {s}: expected NAME=VALUE"))?;
    if name.is_empty() || value.is_empty() {
        return Err(anyhow!("{flag} {s}: expected NAME=VALUE"));
    }
    Ok((name.to_string(), value.to_string()))
}

/// The default output folder: beside the run, its name with `-evaluation`.
pub fn default_out(run: &std::path::Path) -> PathBuf {
    let name = run
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    run.with_file_name(format!("{name}-evaluation"))
}

/// Run `lidarcal evaluate`.
pub fn run(args: &EvaluateArgs) -> Result<()> {
    let candidates = args
        .candidates
        .iter()
        .map(|c| pair("--candidate", c).map(|(name, spec)| CandidateSpec { name, spec }))
        .collect::<Result<Vec<_>>>()?;
    let moved = args
        .lidars
        .iter()
        .map(|l| pair("--lidar", l).map(|(n, p)| (n, PathBuf::from(p))))
        .collect::<Result<Vec<_>>>()?;
    let run_dir = lidarcal_pipeline::output::resolved(&args.run);
    let out = args.out.clone().unwrap_or_else(|| default_out(&run_dir));
    let request = EvaluateRequest {
        run: args.run.clone(),
        candidates,
        moved,
        sensitivity_about: Some(args.sensitivity_about.clone()),
        params: match &args.config {
            Some(path) => Some(lidarcal_pipeline::Config::read(path)?.evaluate),
            None => None,
        },
    };
    // The run and every candidate are checked, then the folder claimed, before any work: a
    // bad candidate or a path that cannot be written fails first, and writes nothing.
    let checked = check(&request)?;
    let mut read = vec![args.run.clone()];
    read.extend(request.moved.iter().map(|(_, p)| p.clone()));
    read.extend(args.config.iter().cloned());
    let mut folder = OutputFolder::claim(&out, "evaluate", args.force, &read)?;
    let mut bars = Bars::new();
    let progress: &mut dyn Progress = if args.quiet { &mut Silent } else { &mut bars };
    let e = evaluate(checked, progress)?;
    super::print_warnings(&e.diagnostics);
    let files = write_evaluation(&mut folder, &e, "")?;
    let report = super::report::write_for(&mut folder);
    folder.finish()?;
    print(&e.json);
    println!(
        "\nwrote {} files to {}",
        files.len() + usize::from(report.is_some()),
        out.display()
    );
    if let Some(r) = report {
        println!("report: {}", r.display());
    }
    Ok(())
}

/// The tables and the verdicts.
pub fn print(e: &EvaluationJson) {
    if e.made_by == "snapshot" {
        println!(
            "{} windows (each scene's sectors about the reference), each lidar against the others where the run places them:",
            e.windows
        );
    } else {
        println!(
            "{} windows of {} s along the run, each lidar against the others where the run places them:",
            e.windows, e.window_s
        );
    }
    for (lidar, l) in &e.lidars {
        println!(
            "\n  {lidar} ({} windows hold its points beside the others'):",
            l.windows_used
        );
        let names: Vec<&String> = l.candidates.keys().collect();
        print!("    {:<26}", "metric");
        for n in &names {
            print!("{:>24}", n);
        }
        println!();
        for m in lidarcal_pipeline::evaluate::Metric::ALL {
            print!("    {:<26}", m.label());
            for n in &names {
                let c = &l.candidates[*n];
                let cell = match (c.metrics.get(m.name()), c.against_final.get(m.name())) {
                    (Some(v), Some(d)) => format!(
                        "{} {} {:.0}%",
                        m.show(v.value),
                        if d.difference > 0.0 {
                            "worse"
                        } else {
                            "better"
                        },
                        100.0 * d.confidence
                    ),
                    (Some(v), None) => m.show(v.value),
                    _ => "-".into(),
                };
                print!("{cell:>24}");
            }
            println!();
        }
        println!("    (worse or better than final, and the confidence that it is; lower is better for every metric)");
        for v in &l.verdicts {
            println!("    {v}");
        }
        for f in &l.flat {
            println!("    {f}");
        }
        let pins: Vec<String> = l
            .sensitivity
            .iter()
            .filter_map(|(axis, a)| {
                let c = a
                    .metrics
                    .get(lidarcal_pipeline::evaluate::Metric::PointToPlane.name())?;
                let min = c.minimum?;
                Some(match a.unit.as_str() {
                    "m" => format!("{axis} {:+.1} cm", 100.0 * min),
                    "s" => format!("{axis} {:+.1} ms", 1000.0 * min),
                    _ => format!("{axis} {min:+.2} deg"),
                })
            })
            .collect();
        if !pins.is_empty() {
            println!(
                "    the point-to-plane curves are lowest, from {}, at: {}",
                l.sensitivity_about,
                pins.join(", ")
            );
        }
    }
    if !e.loop_consistency.is_empty() {
        println!("\n  loop consistency of the motion pairs (the seed's table):");
        for (lidar, lc) in &e.loop_consistency {
            println!(
                "    {lidar}: rotation {:.3} deg, translation {:.2} cm (RMS)",
                lc.rmse_rot_deg,
                100.0 * lc.rmse_trans_m
            );
        }
    }
    println!(
        "\n  merged map: {} leaves, {} occupied, at {} m ({} and {})",
        e.map.leaves, e.map.occupied_leaves, e.map.resolution_m, e.map.bt, e.map.ply
    );
}
