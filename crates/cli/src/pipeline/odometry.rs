//! `lidarcal odometry`: scan folder -> per-lidar odometry -> trajectory and motion covariances.

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::Trajectory;
use lidarcal_core::{Mat6, Pose, Vec6};
use lidarcal_io::covariance::StampedCovariance;
use lidarcal_io::pointcloud::folder::open_scan_folder;
use lidarcal_io::pointcloud::folder::ScanFolder;
use lidarcal_io::pointcloud::read_scan;
use lidarcal_odometry::velocity::body_velocities;
use lidarcal_odometry::{Odometry, OdometryError, OdometryParams, PreparedScan};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The odometry section of a config file (TOML); every field optional, defaults in
/// [`OdometryParams::default`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometryConfig {
    /// Points beyond this are dropped [m].
    pub max_range_m: Option<f64>,
    /// Points nearer than this are dropped [m].
    pub min_range_m: Option<f64>,
    /// Map voxel size [m].
    pub map_voxel_m: Option<f64>,
    /// Scan downsampling voxel [m].
    pub scan_voxel_m: Option<f64>,
    /// Neighbours for point covariances (0: voxel neighbourhood).
    pub k_neighbors: Option<usize>,
    /// Points per map voxel.
    pub max_points_per_voxel: Option<u32>,
    /// Initial correspondence threshold [m].
    pub initial_threshold_m: Option<f64>,
    /// Deskew when points carry time.
    pub deskew: Option<bool>,
    /// 2: a second pass deskewed with the first pass's velocities; 1: one online pass.
    pub deskew_passes: Option<usize>,
    /// Registration iteration limit.
    pub max_iterations: Option<usize>,
    /// Motion covariance inflation.
    pub covariance_inflation: Option<f64>,
    /// Coarse map voxel (0 disables the coarse stage) [m].
    pub coarse_voxel_m: Option<f64>,
    /// Scans whose match is doubtful by more than this rotation are kept out of the map
    /// (0: none) [deg].
    pub doubtful_match_deg: Option<f64>,
}

impl OdometryConfig {
    /// Read a TOML file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        toml::from_str(&text)
            .with_context(|| format!("{}: not a valid odometry config", path.display()))
    }

    /// Apply to the defaults, checking every value.
    pub fn params(&self) -> Result<OdometryParams> {
        let d = OdometryParams::default();
        let p = OdometryParams {
            max_range_m: self.max_range_m.unwrap_or(d.max_range_m),
            min_range_m: self.min_range_m.unwrap_or(d.min_range_m),
            map_voxel_m: self.map_voxel_m.unwrap_or(d.map_voxel_m),
            scan_voxel_m: self.scan_voxel_m.unwrap_or(d.scan_voxel_m),
            k_neighbors: self.k_neighbors.unwrap_or(d.k_neighbors),
            max_points_per_voxel: self.max_points_per_voxel.unwrap_or(d.max_points_per_voxel),
            initial_threshold_m: self.initial_threshold_m.unwrap_or(d.initial_threshold_m),
            min_motion_m: d.min_motion_m,
            deskew: self.deskew.unwrap_or(d.deskew),
            deskew_passes: self.deskew_passes.unwrap_or(d.deskew_passes),
            max_iterations: self.max_iterations.unwrap_or(d.max_iterations),
            covariance_inflation: self.covariance_inflation.unwrap_or(d.covariance_inflation),
            coarse_voxel_m: self.coarse_voxel_m.unwrap_or(d.coarse_voxel_m),
            doubtful_match_deg: self.doubtful_match_deg.unwrap_or(d.doubtful_match_deg),
        };
        for (name, v) in [
            ("max_range_m", p.max_range_m),
            ("map_voxel_m", p.map_voxel_m),
            ("scan_voxel_m", p.scan_voxel_m),
            ("initial_threshold_m", p.initial_threshold_m),
            ("covariance_inflation", p.covariance_inflation),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                bail!("config: {name} must be a positive number, got {v}");
            }
        }
        if !(p.min_range_m >= 0.0 && p.min_range_m < p.max_range_m) {
            bail!(
                "config: min_range_m must be in [0, max_range_m), got {}",
                p.min_range_m
            );
        }
        if !(p.doubtful_match_deg >= 0.0 && p.doubtful_match_deg.is_finite()) {
            bail!(
                "config: doubtful_match_deg must be 0 (off) or a positive number of degrees, got {}",
                p.doubtful_match_deg
            );
        }
        if !(1..=2).contains(&p.deskew_passes) {
            bail!(
                "config: deskew_passes must be 1 or 2, got {}",
                p.deskew_passes
            );
        }
        if p.max_points_per_voxel == 0 || p.max_iterations == 0 {
            bail!("config: max_points_per_voxel and max_iterations must be at least 1");
        }
        Ok(p)
    }
}

/// What the odometry produced.
pub struct OdometryOutput {
    /// `world_from_sensor` per registered scan.
    pub trajectory: Trajectory,
    /// Motion covariance per pose except the first.
    pub covariances: Vec<StampedCovariance>,
    /// Warnings (counts of what was skipped).
    pub warnings: Vec<String>,
}

/// Poses within this many of a sweep on each side fit its velocity in the second pass.
const VELOCITY_HALF_WINDOW: usize = 2;

/// Run odometry over a scan folder: one pass, or, when scans carry per-point times and
/// `params.deskew_passes` is 2, a second pass deskewed with the first pass's velocities.
pub fn run(
    dir: &Path,
    rate_hz: Option<f64>,
    params: OdometryParams,
    progress: bool,
) -> Result<OdometryOutput> {
    let folder = open_scan_folder(dir, rate_hz)?;
    let bar = if progress {
        ProgressBar::new(folder.files.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} scans {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut out = pass(&folder, &params, None, &bar)?;
    if params.deskew && params.deskew_passes >= 2 && out.deskewed > 0 {
        let (stamps, poses): (Vec<f64>, Vec<Pose>) = out
            .frames
            .iter()
            .flatten()
            .map(|f| (f.t_s, f.world_from_sensor))
            .unzip();
        let mut fitted = body_velocities(&stamps, &poses, VELOCITY_HALF_WINDOW).into_iter();
        let velocities: Vec<Option<Vec6>> = out
            .frames
            .iter()
            .map(|f| f.as_ref().and_then(|_| fitted.next().flatten()))
            .collect();
        bar.set_length(2 * folder.files.len() as u64);
        out = pass(&folder, &params, Some(&velocities), &bar)?;
    }
    bar.finish_and_clear();
    finish(dir, out)
}

/// One registered scan.
struct Frame {
    kept_out_of_map: bool,
    t_s: f64,
    world_from_sensor: Pose,
    covariance: Mat6,
}

/// What one pass over the folder gave, per file.
struct Pass {
    frames: Vec<Option<Frame>>,
    deskewed: usize,
    non_finite: usize,
    empty: Vec<String>,
    lost: Vec<String>,
    absolute_times: usize,
}

/// One pass of the odometry over the folder; `velocities` (per file) deskew each sweep with
/// a known velocity instead of the online guess.
fn pass(
    folder: &ScanFolder,
    params: &OdometryParams,
    velocities: Option<&[Option<Vec6>]>,
    bar: &ProgressBar,
) -> Result<Pass> {
    // A reader thread loads (and, when no deskewing is needed, prepares) the next scans while
    // this thread registers the current one.
    enum Item {
        Ready(Box<PreparedScan>),
        Raw(Box<lidarcal_core::PointCloud>),
    }
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(Item, usize)>>(2);
    let files = folder.files.clone();
    let reader_params = params.clone();
    let reader = std::thread::spawn(move || {
        for file in files {
            let item = read_scan(&file)
                .map_err(anyhow::Error::from)
                .map(|(cloud, report)| {
                    let item = if Odometry::needs_deskew(&reader_params, &cloud) {
                        Item::Raw(Box::new(cloud))
                    } else {
                        Item::Ready(Box::new(Odometry::prepare(&reader_params, &cloud)))
                    };
                    (item, report.non_finite_dropped)
                });
            if tx.send(item).is_err() {
                return;
            }
        }
    });
    let mut odo = Odometry::new(params.clone());
    let mut out = Pass {
        frames: Vec::with_capacity(folder.files.len()),
        deskewed: 0,
        non_finite: 0,
        empty: Vec::new(),
        lost: Vec::new(),
        absolute_times: 0,
    };
    for (k, (file, &t)) in folder.files.iter().zip(&folder.stamps_s).enumerate() {
        bar.inc(1);
        let (item, dropped) = rx.recv().context("scan reader stopped")??;
        out.non_finite += dropped;
        // A deskewed scan's pose is the sensor's at the sweep's middle: stamp it there. Point
        // times relative to the scan (under a second) shift the stamp; absolute ones replace
        // it when they agree with it within a second.
        let mut stamp = t;
        let result = match item {
            Item::Ready(scan) => odo.process_prepared(*scan),
            Item::Raw(cloud) => {
                out.deskewed += 1;
                match Odometry::sweep_middle_s(odo.params(), &cloud) {
                    Some(mid) if mid.abs() < 1.0 => stamp = t + mid,
                    Some(mid) if (mid - t).abs() < 1.0 => stamp = mid,
                    Some(_) => out.absolute_times += 1,
                    None => {}
                }
                let known = velocities
                    .and_then(|v| v.get(k).copied().flatten())
                    .zip(Odometry::sweep_span_s(&cloud));
                match known {
                    Some((v, span)) => odo.process_with_sweep_motion(&cloud, &(v * span)),
                    None => odo.process(&cloud),
                }
            }
        };
        out.frames.push(match result {
            Ok(r) => Some(Frame {
                kept_out_of_map: !r.in_map,
                t_s: stamp,
                world_from_sensor: r.world_from_sensor,
                covariance: r.covariance,
            }),
            Err(OdometryError::TooFewPoints(_)) => {
                out.empty.push(file.display().to_string());
                None
            }
            Err(OdometryError::LostTrack(_)) => {
                out.lost.push(file.display().to_string());
                None
            }
        });
    }
    let _ = reader.join();
    Ok(out)
}

/// The trajectory, covariances and warnings of the last pass.
fn finish(dir: &Path, out: Pass) -> Result<OdometryOutput> {
    let Pass {
        frames,
        non_finite,
        empty,
        lost,
        absolute_times,
        ..
    } = out;
    let mut warnings = Vec::new();
    let (mut poses, mut covs) = (Vec::new(), Vec::new());
    let kept_out = frames
        .iter()
        .flatten()
        .filter(|f| f.kept_out_of_map)
        .count();
    if kept_out > 0 {
        warnings.push(format!("{kept_out} scans matched the map ambiguously (rival matches or an unfinished iteration beyond doubtful_match_deg): kept out of the map; their motions carry that uncertainty in the covariance file"));
    }
    for f in frames.into_iter().flatten() {
        if !poses.is_empty() {
            covs.push(StampedCovariance {
                t_s: f.t_s,
                covariance: f.covariance,
            });
        }
        poses.push(StampedPose {
            t_s: f.t_s,
            world_from_sensor: f.world_from_sensor,
        });
    }
    if absolute_times > 0 {
        warnings.push(format!("{absolute_times} scans carry per-point times neither relative to the scan (under 1 s) nor within 1 s of its stamp: those poses are stamped at the scan's stamp, not at their sweep's middle"));
    }
    if non_finite > 0 {
        warnings.push(format!("{non_finite} NaN/inf points dropped"));
    }
    if !empty.is_empty() {
        warnings.push(format!(
            "{} scans skipped for too few usable points (first: {})",
            empty.len(),
            empty[0]
        ));
    }
    if !lost.is_empty() {
        warnings.push(format!(
            "{} scans skipped: no overlap with the map (first: {})",
            lost.len(),
            lost[0]
        ));
    }
    if poses.len() < 2 {
        bail!(
            "{}: fewer than 2 scans could be registered; nothing to write",
            dir.display()
        );
    }
    Ok(OdometryOutput {
        trajectory: Trajectory { poses },
        covariances: covs,
        warnings,
    })
}
