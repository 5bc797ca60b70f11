//! `lidarcal calibrate --lidar NAME=PATH --lidar NAME=PATH [...] [--cov NAME=PATH]
//! [--reference NAME] [--config calib.toml] --out DIR`
//!
//! PATH is a folder of scans (the odometry runs over it) or a trajectory file (any format
//! `handeye` reads) whose motion covariances `--cov` gives. The pipeline's
//! [`calibrate_rig`] does the work; this prints it.

use super::progress::Bars;
use crate::summary::{jump_text, rate_text, time_text};
use anyhow::{anyhow, bail, Result};
use clap::Args;
use lidarcal_pipeline::calibrate::TrackFiles;
use lidarcal_pipeline::export::write_rig;
use lidarcal_pipeline::output::OutputFolder;
use lidarcal_pipeline::rig::{calibrate_rig_with, LidarInput, LidarSource, RigCalibration};
use lidarcal_pipeline::{Config, Progress, Silent};
use std::path::PathBuf;

/// Arguments of `lidarcal calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// A lidar: its frame name and its recording, a folder of scans or a trajectory file
    /// (repeat for every lidar; at least two).
    #[arg(long = "lidar", value_name = "NAME=PATH")]
    pub lidars: Vec<String>,
    /// Which stamp a bag message carries (a lidar given as BAG:/topic): its header's or when
    /// it was recorded.
    #[arg(long, value_enum, default_value_t = super::odometry::Stamp::Header)]
    pub stamp: super::odometry::Stamp,
    /// Hold what the motion cannot determine (planar motion's height, say) at the static
    /// transforms between the lidars' frames in the recordings' /tf_static (lidars given as
    /// BAG:/topic); without it such directions are held at zero and reported.
    #[arg(long)]
    pub tf_static: bool,
    /// Motion covariances of a lidar given as a trajectory file (`timestamp c11 ... c66`).
    #[arg(long = "cov", value_name = "NAME=PATH")]
    pub covs: Vec<String>,
    /// The lidar every extrinsic is expressed in (default: the first --lidar).
    #[arg(long)]
    pub reference: Option<String>,
    /// Config tree (TOML, a section per stage; `--print-config` shows every default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Search the clock offsets only within +- S of association.time_offset_s [s]
    /// (time.max_offset_s); default: every offset at which the recordings overlap.
    #[arg(long)]
    pub max_offset: Option<f64>,
    /// Estimate every extrinsic and clock offset on sliding windows of S seconds and test
    /// whether a mount changed (window.length_s): `auto` (the default) picks the shortest
    /// window whose motion and keyframes determine what the whole recording does; `off` skips it.
    #[arg(long, value_name = "S")]
    pub window: Option<String>,
    /// Windows start S seconds apart (window.step_s; default a quarter of the window).
    #[arg(long, value_name = "S")]
    pub step: Option<String>,
    /// Output folder: new, empty, or an earlier run's (refused unless --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Into a folder holding an earlier run's outputs: remove those (only the files its
    /// manifest lists) first.
    #[arg(long)]
    pub force: bool,
    /// Print the default config tree and exit.
    #[arg(long)]
    pub print_config: bool,
    /// No progress on stderr.
    #[arg(long)]
    pub quiet: bool,
}

fn split(flag: &str, v: &str) -> Result<(String, PathBuf)> {
    let (name, path) = v
        .split_once('=')
        .ok_or_else(|| anyhow!("{flag} '{v}': expected NAME=PATH (e.g. {flag} lidar_a=scans/a)"))?;
    if name.is_empty() || path.is_empty() {
        bail!("{flag} '{v}': expected NAME=PATH with both parts");
    }
    Ok((name.to_string(), PathBuf::from(path)))
}

/// The inputs from the flags: a folder is scans, a file a trajectory.
fn inputs(args: &CalibrateArgs) -> Result<Vec<LidarInput>> {
    let covs = args
        .covs
        .iter()
        .map(|c| split("--cov", c))
        .collect::<Result<Vec<_>>>()?;
    let lidars = args
        .lidars
        .iter()
        .map(|l| split("--lidar", l))
        .collect::<Result<Vec<_>>>()?;
    for (name, _) in &covs {
        if !lidars.iter().any(|l| &l.0 == name) {
            bail!("--cov {name}=...: no --lidar is named '{name}'");
        }
    }
    lidars
        .into_iter()
        .map(|(name, path)| {
            let cov = covs.iter().find(|c| c.0 == name).map(|c| c.1.clone());
            let recording = lidarcal_pipeline::recording::split_source(&path.to_string_lossy());
            let source = if let Some((bag, topic)) = recording {
                if cov.is_some() {
                    bail!("--cov {name}=...: lidar '{name}' is a bag topic; --cov is for a trajectory file");
                }
                LidarSource::Recording {
                    path: bag,
                    topic,
                    stamps: args.stamp.into(),
                }
            } else if path.is_dir() && lidarcal_pipeline::bag::Bag::open(&path).is_ok() && !has_scans(&path) {
                bail!("--lidar {name}={}: a ROS2 bag folder; name the topic: {name}={}:/TOPIC (`lidarcal info {}` lists them)", path.display(), path.display(), path.display());
            } else if path.is_dir() {
                if cov.is_some() {
                    bail!("--cov {name}=...: lidar '{name}' is a folder of scans, whose covariances the odometry computes; --cov is for a trajectory file");
                }
                LidarSource::Scans(path)
            } else if path.is_file() && lidarcal_pipeline::bag::sniff(&path).is_ok() {
                bail!("--lidar {name}={}: a recording; name the topic: {name}={}:/TOPIC (`lidarcal info {}` lists them)", path.display(), path.display(), path.display());
            } else if path.is_file() {
                LidarSource::Trajectory(TrackFiles {
                    trajectory: path,
                    format: None,
                    times: None,
                    covariance: cov,
                })
            } else {
                bail!("--lidar {name}={}: no such file or folder", path.display());
            };
            Ok(LidarInput { name, source })
        })
        .collect()
}

/// A folder holding scan files (a ROS2 bag folder holds none).
fn has_scans(dir: &std::path::Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            matches!(
                e.path().extension().and_then(|x| x.to_str()),
                Some("pcd") | Some("ply") | Some("bin")
            )
        })
    })
}

/// Run the command.
pub fn run(args: &CalibrateArgs) -> Result<()> {
    if args.print_config {
        print!("{}", Config::default().annotated_toml()?);
        return Ok(());
    }
    let out = args
        .out
        .as_ref()
        .ok_or_else(|| anyhow!("--out DIR is required: the folder the results are written to"))?;
    let mut config = match &args.config {
        Some(path) => Config::read(path)?,
        None => Config::default(),
    };
    if let Some(m) = args.max_offset {
        config.time.max_offset_s = Some(m);
    }
    if let Some(w) = &args.window {
        if w.trim() == "off" {
            config.window.enabled = false;
        } else {
            config.window.enabled = true;
            config.window.length_s = lidarcal_sync::AutoSeconds::parse(w)
                .map_err(|e| anyhow!("--window (window.length_s): {e}, or `off`"))?;
        }
    }
    if let Some(s) = &args.step {
        config.window.step_s = lidarcal_sync::AutoSeconds::parse(s)
            .map_err(|e| anyhow!("--step (window.step_s): {e}"))?;
    }
    config.validate()?;
    let inputs = inputs(args)?;
    for l in &inputs {
        lidarcal_core::check_name(&l.name)?;
    }
    if let Some(r) = &args.reference {
        lidarcal_core::check_name(r)?;
    }
    let mut read: Vec<PathBuf> = inputs.iter().flat_map(|l| l.source.paths()).collect();
    read.extend(args.config.iter().cloned());
    let mut folder = OutputFolder::claim(out, "calibrate", args.force, &read)?;
    let mut bars = Bars::new();
    let progress: &mut dyn Progress = if args.quiet { &mut Silent } else { &mut bars };
    let rig = calibrate_rig_with(
        &inputs,
        args.reference.as_deref(),
        args.tf_static,
        &config,
        progress,
    )?;
    super::print_warnings(&rig.diagnostics);
    let command: Vec<String> = std::env::args().collect();
    let files = write_rig(&mut folder, &rig, &config, &command)?;
    // Every lidar's motion came from its scans (an odometry ran), so there are scans to draw.
    let from_scans = rig.tracks.iter().all(|t| t.odometry.is_some());
    super::report::pictures_for(&mut folder, from_scans, progress);
    let report = super::report::write_for(&mut folder);
    folder.finish()?;
    print_rig(&rig);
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

fn print_rig(rig: &RigCalibration) {
    let joint = rig.joint.is_some();
    println!(
        "{} lidars against {}{}:",
        rig.names.len(),
        rig.names[0],
        if joint {
            " (joint estimate over every pair)"
        } else {
            ""
        }
    );
    for (r, p) in rig.results.iter().zip(rig.pairwise.iter()) {
        let t = r.translation_m;
        let e = r.rotation_rpy_deg;
        let c = &r.covariance_ros;
        let sd = |k: usize| c[k][k].max(0.0).sqrt();
        println!("  {} in {}:", r.child_frame, r.parent_frame);
        println!(
            "    translation [m]  {:>9.4} {:>9.4} {:>9.4}   ± {:.4} {:.4} {:.4}",
            t[0],
            t[1],
            t[2],
            sd(0),
            sd(1),
            sd(2)
        );
        println!(
            "    rpy [deg]        {:>9.3} {:>9.3} {:>9.3}   ± {:.3} {:.3} {:.3} (about the parent's axes)",
            e[0], e[1], e[2], sd(3).to_degrees(), sd(4).to_degrees(), sd(5).to_degrees()
        );
        let mut time = p.calibration.time.clone();
        time.offset_s = r.time_offset_s;
        let cross = time
            .covariance
            .cross(lidarcal_pipeline::clock::Term::Offset);
        time.covariance
            .set_offset(r.time_offset_std_s.powi(2), cross);
        println!("    clock offset     {}", offset_text(&time, r));
        if let Some(rate) = rate_text(&time) {
            println!("    clock rate       {rate}");
        }
        if let Some(jump) = jump_text(&time) {
            println!("    clock jump       {jump}");
        }
        match &p.calibration.pair_interval.reason {
            Some(why) => println!("    pair interval    {why}"),
            None => println!(
                "    pair interval    {} s (given)",
                p.calibration.pair_interval.seconds
            ),
        }
        if let Some(m) = &r.map_refinement {
            let verdict = if m.directions == 0 && m.motion_scale == 0.0 {
                "the motion's answer set aside (the search found the extrinsic in another basin): the result is the map's alone".to_string()
            } else if m.motion_scale > 1.0 {
                format!(
                    "the motion's covariance x {:.2} before the fusion",
                    m.motion_scale
                )
            } else {
                "within their expectation".into()
            };
            println!(
                "    map refinement   {} of {} keyframes; motion and map differ by {:.1} (squared Mahalanobis) over {} directions: {verdict}",
                m.used, m.keyframes, m.disagreement, m.directions
            );
        }
        if let Some(m) = &r.map_refinement {
            println!("    determined by    {}", sources_text(m, r));
        }
        if let Some(text) = mount_text(rig, r) {
            println!("    mount            {text}");
        }
        for d in &r.observability.unobservable {
            println!("    NOT determined: {}: {}", d.label, d.reason);
        }
    }
    for l in lidarcal_pipeline::export::pairwise_loops(rig) {
        println!(
            "  loop {} -> {} -> {} of the pairwise estimates: {:.3} deg, {:.2} cm, {:+.3} ms (the joint estimate closes it)",
            l.lidars[0],
            l.lidars[1],
            l.lidars[2],
            l.rotation_deg,
            100.0 * l.translation_m,
            1e3 * l.time_offset_s
        );
    }
    for (stage, seconds) in &rig.timings {
        println!("  {seconds:7.2} s  {stage}");
    }
}

/// The mount over time in words: the change found, or how small a change would have been.
pub(crate) fn mount_text(
    rig: &RigCalibration,
    r: &lidarcal_core::CalibrationResult,
) -> Option<String> {
    let w = rig.windows.as_ref()?;
    let h = w.lidars.iter().find(|h| h.lidar == r.child_frame)?;
    if let Some(c) = &r.mount_change {
        let [x, y, z] = c.rotation_change_deg;
        let [tx, ty, tz] = c.translation_change_m;
        let b = &c.before;
        return Some(format!(
            "CHANGED at {:.1} s ({:.1}-{:.1} s): turned {:.2} deg (about x {x:+.2}, y {y:+.2}, z {z:+.2}) and moved {:.1} mm (x {:+.1}, y {:+.1}, z {:+.1}); the result above is the mount after it; before it: translation {:.4} {:.4} {:.4} m, rpy {:.3} {:.3} {:.3} deg",
            c.at_s,
            c.at_range_s[0],
            c.at_range_s[1],
            (x * x + y * y + z * z).sqrt(),
            1e3 * (tx * tx + ty * ty + tz * tz).sqrt(),
            1e3 * tx,
            1e3 * ty,
            1e3 * tz,
            b.translation_m[0],
            b.translation_m[1],
            b.translation_m[2],
            b.rotation_rpy_deg[0],
            b.rotation_rpy_deg[1],
            b.rotation_rpy_deg[2],
        ));
    }
    let t = h.test.as_ref()?;
    let axes = ["x", "y", "z"];
    let list = |v: &[f64], scale: f64, unit: &str, digits: usize| -> String {
        v.iter()
            .zip(axes)
            .filter(|(d, _)| d.is_finite())
            .map(|(d, a)| format!("{a} {:.*}{unit}", digits, d * scale))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let rot: Vec<f64> = t.detectable[3..].iter().map(|v| v.to_degrees()).collect();
    Some(format!(
        "stable over {} windows of {:.1} s: a step of {} deg or {} mm would have been found (for a change between {:.0} and {:.0} s; about the parent's axes)",
        h.windows.len(),
        w.length_s,
        list(&rot, 1.0, "", 2),
        list(&t.detectable[..3], 1e3, "", 1),
        t.detectable_within_s.0,
        t.detectable_within_s.1
    ))
}

/// The clock offset as the summary states it: the motion's, or, where the motion could not
/// tell it and the map's keyframes did, theirs.
fn offset_text(
    time: &lidarcal_pipeline::clock::ClockModel,
    r: &lidarcal_core::CalibrationResult,
) -> String {
    use lidarcal_pipeline::clock::TimeStatus;
    let open = r
        .observability
        .unobservable
        .iter()
        .any(|u| u.label == lidarcal_pipeline::result::TIME_OFFSET_LABEL);
    match (&time.status, open, &r.map_refinement) {
        (TimeStatus::Unobservable { .. }, false, _) if r.mount_change.is_some() => format!(
            "{:+.3} ms ± {:.3} ms (the whole recording could not tell it, its mount having changed; each side of the change did)",
            r.time_offset_s * 1e3,
            r.time_offset_std_s * 1e3
        ),
        (TimeStatus::Unobservable { .. }, false, Some(_)) => format!(
            "{:+.3} ms ± {:.3} ms (the motion could not tell it; the map's keyframes determined it)",
            r.time_offset_s * 1e3,
            r.time_offset_std_s * 1e3
        ),
        (TimeStatus::Unobservable { .. }, true, Some(_)) => format!(
            "{:+.3} ms: NOT determined (see below)",
            r.time_offset_s * 1e3
        ),
        _ => time_text(time),
    }
}

/// Which parts came from the motion, which from the lidars' overlap (the map), and which
/// from both, in words.
fn sources_text(
    m: &lidarcal_core::result::MapEstimateJson,
    r: &lidarcal_core::CalibrationResult,
) -> String {
    const PARTS: [&str; 7] = ["x", "y", "z", "roll", "pitch", "yaw", "clock offset"];
    let mut by: Vec<(&str, Vec<&str>)> = Vec::new();
    let offset_open = r
        .observability
        .unobservable
        .iter()
        .any(|u| u.label == lidarcal_pipeline::result::TIME_OFFSET_LABEL);
    for (i, (part, share)) in PARTS.iter().zip(m.overlap_share).enumerate() {
        let not_determined = i < 6
            && r.observability
                .unobservable
                .iter()
                .any(|u| u.direction[i].abs() > 0.7);
        if share < 0.0 || not_determined || (i == 6 && offset_open) {
            continue;
        }
        let source = lidarcal_core::result::source_of(share);
        match by.iter_mut().find(|(s, _)| *s == source) {
            Some((_, parts)) => parts.push(part),
            None => by.push((source, vec![part])),
        }
    }
    let held = r.observability.unobservable.len();
    let mut text: Vec<String> = by
        .iter()
        .map(|(source, parts)| format!("{source}: {}", parts.join(" ")))
        .collect();
    if held > 0 {
        text.push(format!("{held} part(s) NOT determined (below)"));
    }
    text.join("; ")
}
