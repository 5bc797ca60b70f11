//! `lidarcal snapshot (--lidar NAME=FILE ... | --scene DIR ...) [--reference NAME]
//! [--guess NAME=x,y,z,roll,pitch,yaw] [--config calib.toml] --out DIR`
//!
//! A parked rig: in each scene one scan per lidar taken at the same time. `--lidar` gives
//! one scene file by file; `--scene` a folder per scene holding one scan per lidar, named by
//! the lidar (`top.pcd`, `left.pcd`: PJLab's layout). The pipeline's
//! [`calibrate_snapshots`] does the work; this prints it.

use anyhow::{anyhow, bail, Result};
use clap::Args;
use lidarcal_core::Pose;
use lidarcal_pipeline::export::write_snapshots;
use lidarcal_pipeline::output::OutputFolder;
use lidarcal_pipeline::snapshot::{
    calibrate_snapshots, pose_from_xyz_rpy_deg, SnapshotCalibration, SnapshotScan, SnapshotScene,
};
use lidarcal_pipeline::Config;
use std::path::{Path, PathBuf};

/// Arguments of `lidarcal snapshot`.
#[derive(Args, Debug)]
pub struct SnapshotArgs {
    /// A lidar and its scan of the one scene: a scan file, or a recording's point-cloud topic
    /// (BAG:/topic: the reference's middle message, the others' nearest to it), repeat for
    /// every lidar; the first is the reference unless --reference names another.
    #[arg(long = "lidar", value_name = "NAME=FILE")]
    pub lidars: Vec<String>,
    /// Which stamp a recorded message carries: its header's or when it was recorded.
    #[arg(long, value_enum, default_value_t = super::odometry::Stamp::Header)]
    pub stamp: super::odometry::Stamp,
    /// A scene: a folder holding one scan per lidar, each named by its lidar (NAME.pcd,
    /// .ply or .bin, or NAME-STAMP.pcd with a time stamp); repeat for more scenes, whose spread gives the uncertainty (three or
    /// more).
    #[arg(long = "scene", value_name = "DIR")]
    pub scenes: Vec<PathBuf>,
    /// The lidar every extrinsic is expressed in (default: the first --lidar; with --scene,
    /// the lidar whose first scan holds the most points).
    #[arg(long)]
    pub reference: Option<String>,
    /// A first guess of a lidar's pose in the reference's frame: x,y,z [m], roll,pitch,yaw
    /// [deg] (R = Rz(yaw) Ry(pitch) Rx(roll)). Optional: every orientation is searched; the
    /// guess's translation is where the search starts (without one: the reference's origin;
    /// a lidar more than about half a metre from there may be missed).
    #[arg(long = "guess", value_name = "NAME=x,y,z,roll,pitch,yaw")]
    pub guesses: Vec<String>,
    /// Config tree (TOML; the `[odometry]` range filter and the `[refine]` matching are used).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output folder: new, empty, or an earlier run's (refused unless --force).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Into a folder holding an earlier run's outputs: remove those (only the files its
    /// manifest lists) first.
    #[arg(long)]
    pub force: bool,
}

/// The scan files in `dir`, by lidar name (the file stem), sorted by name.
fn scans_in(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| anyhow!("--scene {}: cannot read the folder: {e}", dir.display()))?;
    let mut out: Vec<(String, PathBuf)> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && matches!(
                    p.extension().and_then(|x| x.to_str()),
                    Some("pcd") | Some("ply") | Some("bin")
                )
        })
        .filter_map(|p| Some((lidar_name(p.file_stem()?.to_str()?), p)))
        .collect();
    out.sort();
    for w in out.windows(2) {
        if w[0].0 == w[1].0 {
            bail!(
                "--scene {}: two scans of lidar '{}' ({} and {}); keep one per lidar",
                dir.display(),
                w[0].0,
                w[0].1.display(),
                w[1].1.display()
            );
        }
    }
    if out.len() < 2 {
        bail!(
            "--scene {}: {} scan file(s) (.pcd, .ply, .bin); a scene needs one per lidar, at least two, each named by its lidar",
            dir.display(),
            out.len()
        );
    }
    Ok(out)
}

/// A scan file's lidar: its stem without a trailing time stamp (a `-` or `_` and then only
/// digits and separators, at least six digits): `left-2022-02-15-17-36-04-414` is `left`,
/// `qt_201` stays `qt_201`.
fn lidar_name(stem: &str) -> String {
    let is_stamp = |s: &str| {
        s.chars().all(|c| c.is_ascii_digit() || "-_.:".contains(c))
            && s.chars().filter(|c| c.is_ascii_digit()).count() >= 6
    };
    stem.char_indices()
        .filter(|(i, c)| *i > 0 && (*c == '-' || *c == '_'))
        .map(|(i, _)| i)
        .find(|&i| is_stamp(&stem[i..]))
        .map_or_else(|| stem.to_string(), |i| stem[..i].to_string())
}

/// The lidars' names (the reference first) and the scenes, from the flags.
fn scenes(args: &SnapshotArgs) -> Result<(Vec<String>, Vec<SnapshotScene>)> {
    let (mut names, mut scenes) = match (args.lidars.is_empty(), args.scenes.is_empty()) {
        (false, false) => bail!("give the scans either by --lidar NAME=FILE (one scene) or by --scene DIR, not both"),
        (true, true) => bail!("no scans: give --lidar NAME=FILE for every lidar (one scene), or --scene DIR per scene"),
        (false, true) => {
            let mut names = Vec::new();
            let mut files = Vec::new();
            for l in &args.lidars {
                let (name, path) = l.split_once('=').ok_or_else(|| {
                    anyhow!("--lidar '{l}': expected NAME=FILE (e.g. --lidar top=scene/top.pcd)")
                })?;
                if name.is_empty() || path.is_empty() {
                    bail!("--lidar '{l}': expected NAME=FILE with both parts");
                }
                if names.iter().any(|n| n == name) {
                    bail!("--lidar {name}=...: given twice");
                }
                let scan = match lidarcal_pipeline::recording::split_source(path) {
                    Some((bag, topic)) => SnapshotScan::Topic {
                        path: bag,
                        topic,
                        stamps: args.stamp.into(),
                    },
                    None if !Path::new(path).is_file() => {
                        bail!("--lidar {name}={path}: no such file")
                    }
                    None if lidarcal_pipeline::bag::sniff(Path::new(path)).is_ok() => bail!(
                        "--lidar {name}={path}: a recording; name the topic: {name}={path}:/TOPIC (`lidarcal info {path}` lists them)"
                    ),
                    None => SnapshotScan::File(PathBuf::from(path)),
                };
                names.push(name.to_string());
                files.push(scan);
            }
            let scene = SnapshotScene {
                label: "1".into(),
                scans: files,
            };
            (names, vec![scene])
        }
        (true, false) => {
            let first = scans_in(&args.scenes[0])?;
            let names: Vec<String> = first.iter().map(|(n, _)| n.clone()).collect();
            let mut scenes = Vec::new();
            for dir in &args.scenes {
                let found = scans_in(dir)?;
                let listed: Vec<&String> = found.iter().map(|(n, _)| n).collect();
                if listed != names.iter().collect::<Vec<_>>() {
                    bail!(
                        "--scene {}: holds scans of {:?}, the first scene ({}) of {:?}: every scene needs one scan of every lidar",
                        dir.display(),
                        listed,
                        args.scenes[0].display(),
                        names
                    );
                }
                scenes.push(SnapshotScene {
                    label: dir.display().to_string(),
                    scans: found
                        .into_iter()
                        .map(|(_, p)| SnapshotScan::File(p))
                        .collect(),
                });
            }
            (names, scenes)
        }
    };
    let k = match &args.reference {
        Some(r) => names.iter().position(|n| n == r).ok_or_else(|| {
            anyhow!(
                "--reference {r}: no lidar is named '{r}' (lidars: {})",
                names.join(", ")
            )
        })?,
        None if !args.scenes.is_empty() => {
            let k = densest(&scenes[0])?;
            eprintln!(
                "reference: {} (its scan in {} holds the most points; --reference NAME chooses another)",
                names[k], scenes[0].label
            );
            k
        }
        None => 0,
    };
    reorder(&mut names, &mut scenes, k);
    Ok((names, scenes))
}

/// Lidar `k` moved to the front of the names and of every scene's scans.
fn reorder(names: &mut Vec<String>, scenes: &mut [SnapshotScene], k: usize) {
    let n = names.remove(k);
    names.insert(0, n);
    for s in scenes {
        let p = s.scans.remove(k);
        s.scans.insert(0, p);
    }
}

/// The lidar whose scan in `scene` holds the most points.
fn densest(scene: &SnapshotScene) -> Result<usize> {
    let mut best = (0, 0);
    for (k, scan) in scene.scans.iter().enumerate() {
        let SnapshotScan::File(path) = scan else {
            continue;
        };
        let (cloud, _) = lidarcal_io::pointcloud::read_scan(path)?;
        if cloud.points.len() > best.1 {
            best = (k, cloud.points.len());
        }
    }
    Ok(best.0)
}

/// `--guess NAME=x,y,z,roll,pitch,yaw`.
fn guess(flag: &str) -> Result<(String, Pose)> {
    let (name, values) = flag
        .split_once('=')
        .ok_or_else(|| anyhow!("--guess '{flag}': expected NAME=x,y,z,roll,pitch,yaw"))?;
    let v: Vec<f64> = values
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| {
            anyhow!("--guess {flag}: {e}; expected six numbers x,y,z [m], roll,pitch,yaw [deg]")
        })?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        bail!(
            "--guess {flag}: expected six finite numbers x,y,z [m], roll,pitch,yaw [deg]; got {}",
            v.len()
        );
    }
    Ok((
        name.to_string(),
        pose_from_xyz_rpy_deg([v[0], v[1], v[2], v[3], v[4], v[5]]),
    ))
}

/// Run the command.
pub fn run(args: &SnapshotArgs) -> Result<()> {
    let out = args
        .out
        .as_ref()
        .ok_or_else(|| anyhow!("--out DIR is required: the folder the results are written to"))?;
    let config = match &args.config {
        Some(path) => Config::read(path)?,
        None => Config::default(),
    };
    config.validate()?;
    let (names, scenes) = scenes(args)?;
    let guesses = args
        .guesses
        .iter()
        .map(|g| guess(g))
        .collect::<Result<Vec<_>>>()?;
    for name in &names {
        lidarcal_core::check_name(name)?;
    }
    let mut read: Vec<PathBuf> = args.scenes.clone();
    for scene in &scenes {
        for scan in &scene.scans {
            read.push(match scan {
                SnapshotScan::File(p) => p.clone(),
                SnapshotScan::Topic { path, .. } => path.clone(),
            });
        }
    }
    read.extend(args.config.iter().cloned());
    let mut folder = OutputFolder::claim(out, "snapshot", args.force, &read)?;
    let cal = calibrate_snapshots(&names, &scenes, &guesses, &config)?;
    super::print_warnings(&cal.diagnostics);
    let command: Vec<String> = std::env::args().collect();
    let files = write_snapshots(&mut folder, (&cal, &scenes), &config, &command)?;
    super::report::pictures_for(&mut folder, true, &mut lidarcal_pipeline::Silent);
    let report = super::report::write_for(&mut folder);
    folder.finish()?;
    print(&cal);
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

fn print(cal: &SnapshotCalibration) {
    println!(
        "{} lidars against {} (a parked rig: one scan per lidar per scene):",
        cal.names.len(),
        cal.names[0]
    );
    for (l, r) in cal.lidars.iter().zip(&cal.results) {
        let t = r.translation_m;
        let e = r.rotation_rpy_deg;
        println!("  {} in {}:", r.child_frame, r.parent_frame);
        match &l.covariance {
            Some(_) => {
                let c = &r.covariance_ros;
                let sd = |k: usize| c[k][k].max(0.0).sqrt();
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
                    "    rpy [deg]        {:>9.3} {:>9.3} {:>9.3}   ± {:.3} {:.3} {:.3} (about the parent's axes; the scenes' spread)",
                    e[0], e[1], e[2], sd(3).to_degrees(), sd(4).to_degrees(), sd(5).to_degrees()
                );
            }
            None => {
                println!(
                    "    translation [m]  {:>9.4} {:>9.4} {:>9.4}   (uncertainty not stated: fewer than 3 scenes)",
                    t[0], t[1], t[2]
                );
                println!(
                    "    rpy [deg]        {:>9.3} {:>9.3} {:>9.3}",
                    e[0], e[1], e[2]
                );
            }
        }
        for s in &l.scenes {
            let d = l.a_from_b.inverse() * s.a_from_b;
            let runner = s.runner_up_fraction.map_or(String::new(), |f| {
                format!(", the next pose {:.0}%", 100.0 * f)
            });
            println!(
                "    scene {}: {:.0}% of its points matched{runner}; {:.2} cm / {:.3} deg from the estimate{}",
                s.scene,
                100.0 * s.matched_fraction,
                100.0 * d.translation.vector.norm(),
                d.rotation.angle().to_degrees(),
                s.left_out.as_ref().map_or(String::new(), |w| format!(" (left out: {w})"))
            );
        }
        println!("    clock offset     not measured (a snapshot)");
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_scan_file_is_named_by_its_lidar() {
        for (stem, name) in [
            ("left-2022-02-15-17-36-04-414", "left"),
            ("top", "top"),
            ("qt_201", "qt_201"),
            ("lidar_a_1650000000123", "lidar_a"),
            ("front_lidar", "front_lidar"),
            ("2022-02-15", "2022-02-15"),
        ] {
            assert_eq!(super::lidar_name(stem), name, "{stem}");
        }
    }
}
