//! Per-lidar odometry of a scan source: the odometry crate's [`run_sequence`], its frames as a
//! trajectory with motion covariances, and what it skipped as warnings.

use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use crate::progress::Progress;
use crate::source::FolderSource;
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::Trajectory;
use lidarcal_io::covariance::StampedCovariance;
use lidarcal_odometry::sequence::{ReadScan, ScanReadError};
use lidarcal_odometry::{run_sequence, scene, OdometryParams, OdometryRun, ScanSource, Scene};
use std::path::Path;

/// What the odometry produced.
#[derive(Clone, Debug)]
pub struct OdometryOutput {
    /// `world_from_sensor` per registered scan.
    pub trajectory: Trajectory,
    /// Motion covariance per pose except the first.
    pub covariances: Vec<StampedCovariance>,
    /// Counts of what was skipped or doubted.
    pub diagnostics: Diagnostics,
    /// The parameters the odometry ran with (fitted to the scene, see [`fit_to_scene`]).
    pub params: OdometryParams,
    /// What the scans said of the scene (`None`: not fitted).
    pub scene: Option<Scene>,
}

impl OdometryOutput {
    /// Length of the path travelled [m].
    pub fn path_length_m(&self) -> f64 {
        self.trajectory
            .poses
            .windows(2)
            .map(|w| {
                (w[1].world_from_sensor.translation.vector
                    - w[0].world_from_sensor.translation.vector)
                    .norm()
            })
            .sum()
    }
}

/// Odometry over the scan folder `dir` (see [`odometry_of`]).
pub fn odometry_of_folder(
    dir: &Path,
    rate_hz: Option<f64>,
    params: &OdometryParams,
    progress: &mut dyn Progress,
) -> Result<OdometryOutput, PipelineError> {
    params.validate()?;
    let source = FolderSource::open(dir, rate_hz)?;
    let mut out = odometry_of(&source, &dir.display().to_string(), params, progress)?;
    let unused = source.folder.unused_stamp_lines;
    if unused > 0 {
        let mut first = Diagnostics::default();
        let kind = Kind::UnusedStampLines {
            folder: dir.display().to_string(),
            files: source.folder.files.len(),
        };
        first.push(unused, kind);
        first.append(std::mem::take(&mut out.diagnostics));
        out.diagnostics = first;
    }
    Ok(out)
}

/// Odometry over a topic of point clouds in a recording (see [`crate::recording::BagScans`]);
/// what opening the topic found comes first in the warnings.
pub fn odometry_of_recording(
    path: &Path,
    topic: &str,
    stamps: crate::recording::StampSource,
    params: &OdometryParams,
    progress: &mut dyn Progress,
) -> Result<OdometryOutput, PipelineError> {
    params.validate()?;
    let source = crate::recording::BagScans::open(path, topic, stamps)?;
    let mut out = odometry_of(
        &source,
        &format!("{}:{topic}", path.display()),
        params,
        progress,
    )?;
    let mut all = source.diagnostics.clone();
    all.warnings.append(&mut out.diagnostics.warnings);
    out.diagnostics = all;
    Ok(out)
}

/// Odometry over `source` (named `origin` in messages): one pass, or, when scans carry
/// per-point times and `params.deskew_passes` is 2, a second pass deskewed with the first
/// pass's velocities.
pub fn odometry_of(
    source: &dyn ScanSource,
    origin: &str,
    params: &OdometryParams,
    progress: &mut dyn Progress,
) -> Result<OdometryOutput, PipelineError> {
    params.validate()?;
    let (fitted, scene, mut read) = fit_to_scene(source, params);
    fitted.validate()?;
    // The scans the fit read among the first few are handed to the odometry, not read again
    // (on a short sequence they are all of its scans: 9 of 10 HDL-64E scans, whose reading
    // was a sixth of the whole run's CPU time). A later one would be held in memory until the
    // odometry reaches it, for one read saved in thousands.
    read.retain(|(k, _)| *k < PREFETCH_SPAN);
    let source = Prefetched::new(source, read);
    let stage = format!("odometry of {origin}");
    progress.start(&stage, source.len());
    let start = std::time::Instant::now();
    let run = run_sequence(&source, &fitted, &mut |done, total| {
        progress.advance(done, total)
    })?;
    progress.finish(&stage, start.elapsed().as_secs_f64());
    let mut out = output(&source, origin, run, fitted)?;
    out.scene = scene;
    Ok(out)
}

/// `params` fitted to the scene of a few scans spread through `source`
/// ([`lidarcal_odometry::scene`]), and those scans as read, by index; as given when
/// `fit_to_scene` is off or no sampled scan could be read (the odometry then reports the
/// unreadable ones itself).
pub fn fit_to_scene(
    source: &dyn ScanSource,
    params: &OdometryParams,
) -> (OdometryParams, Option<Scene>, Vec<(usize, ReadScan)>) {
    if !params.fit_to_scene {
        return (params.clone(), None, Vec::new());
    }
    let picks = scene::sampled_scans(source);
    let read = |k: &usize| source.read(*k).ok().map(|r| (*k, r));
    // Files side by side (the reads are most of the fit's cost: 9 HDL-64E scans, 30 ms);
    // a stream in order.
    let read: Vec<_> = if source.reads_any_scan_cheaply() {
        use rayon::prelude::*;
        picks.par_iter().filter_map(read).collect()
    } else {
        picks.iter().filter_map(read).collect()
    };
    match Scene::of(read.iter().map(|(_, r)| &r.cloud)) {
        Some(s) => (params.fitted(&s), Some(s), read),
        None => (params.clone(), None, read),
    }
}

/// Scans the scene fit read are kept for the odometry only among the first this many.
pub const PREFETCH_SPAN: usize = 2 * scene::SAMPLED_SCANS;

/// A scan source whose first read of some scans is served from scans already read (the
/// scene fit's); every other read, and a second read of those, goes to the source. Each is
/// handed over once and then dropped, so they are held only until the odometry reaches them.
pub struct Prefetched<'a> {
    source: &'a dyn ScanSource,
    read: std::sync::Mutex<std::collections::HashMap<usize, ReadScan>>,
}

impl<'a> Prefetched<'a> {
    /// `source`, with `read` (index, scan) served first.
    pub fn new(source: &'a dyn ScanSource, read: Vec<(usize, ReadScan)>) -> Self {
        Self {
            source,
            read: std::sync::Mutex::new(read.into_iter().collect()),
        }
    }
}

impl ScanSource for Prefetched<'_> {
    fn len(&self) -> usize {
        self.source.len()
    }

    fn stamp_s(&self, k: usize) -> f64 {
        self.source.stamp_s(k)
    }

    fn name(&self, k: usize) -> String {
        self.source.name(k)
    }

    fn read(&self, k: usize) -> Result<ReadScan, ScanReadError> {
        // A poisoned lock (a panic elsewhere while it was held) only loses the cache.
        let held = self.read.lock().ok().and_then(|mut m| m.remove(&k));
        match held {
            Some(scan) => Ok(scan),
            None => self.source.read(k),
        }
    }

    fn reads_any_scan_cheaply(&self) -> bool {
        self.source.reads_any_scan_cheaply()
    }
}

/// A line for the user on what the fit chose.
pub fn describe_fit(out: &OdometryOutput) -> Option<String> {
    let s = out.scene?;
    let p = &out.params;
    let body = if s.body_fraction >= 0.01 {
        format!(
            " ({:.0}% of the returns, fixed in the lidar's frame, taken for the robot itself and left out)",
            100.0 * s.body_fraction
        )
    } else {
        String::new()
    };
    let given = if p.given.is_empty() {
        ""
    } else {
        "; a config's keys win"
    };
    Some(if s.keeps_defaults() {
        let whose = if p.given.is_empty() {
            "the defaults"
        } else {
            "the config's where it gave them, else the defaults"
        };
        format!(
            "scene: median range {:.2} m over {} scans{body}, an open scene: voxels {} / {} m ({whose})",
            s.median_range_m, s.scans, p.map_voxel_m, p.scan_voxel_m
        )
    } else if s.is_open() {
        format!(
            "scene: median range {:.2} m over {} scans{body}, open but nearer than {} m: map voxel {:.2} m, scan voxel {:.2} m, rotation floor {:.3} deg, inflation {:.2} (odometry.fit_to_scene{given})",
            s.median_range_m,
            s.scans,
            scene::MAP_OPEN_RANGE_M,
            p.map_voxel_m,
            p.scan_voxel_m,
            p.covariance_floor_deg,
            p.covariance_inflation
        )
    } else {
        format!(
            "scene: median range {:.2} m over {} scans{body}, narrower than {} m: voxels {:.2} / {:.2} m, near-range cut {:.2} m, rotation floor {:.3} deg, inflation {:.2} (odometry.fit_to_scene; a config's keys win)",
            s.median_range_m,
            s.scans,
            scene::OPEN_SCENE_RANGE_M,
            p.map_voxel_m,
            p.scan_voxel_m,
            p.min_range_m,
            p.covariance_floor_deg,
            p.covariance_inflation
        )
    })
}

/// The trajectory, covariances and warnings of a finished run.
fn output(
    source: &dyn ScanSource,
    origin: &str,
    run: OdometryRun,
    params: OdometryParams,
) -> Result<OdometryOutput, PipelineError> {
    let mut diagnostics = Diagnostics::default();
    let kept_out = run.kept_out_of_map();
    if kept_out > 0 {
        diagnostics.push(kept_out, Kind::AmbiguousMatches);
    }
    let held = run.held_to_prediction();
    if held > 0 {
        diagnostics.push(held, Kind::HeldToPrediction);
    }
    if run.timeless_scans > 0 {
        let n = run.timeless_scans;
        diagnostics.push(n, Kind::TimelessScans);
    }
    if run.unrelated_times > 0 {
        let n = run.unrelated_times;
        let kind = Kind::UnrelatedPointTimes {
            relative_limit_s: lidarcal_odometry::sequence::RELATIVE_TIME_LIMIT_S,
            absolute_s: lidarcal_odometry::sequence::ABSOLUTE_TIME_AGREEMENT_S,
        };
        diagnostics.push(n, kind);
    }
    if let Some(first) = &run.first_unreadable {
        let n = run.unreadable.len();
        let first = first.to_string();
        diagnostics.push(n, Kind::UnreadableScans { first });
    }
    if run.non_finite_points > 0 {
        let n = run.non_finite_points;
        diagnostics.push(n, Kind::NonFinitePoints { origin: None });
    }
    if let Some(&first) = run.too_few_points.first() {
        let n = run.too_few_points.len();
        let first = source.name(first);
        diagnostics.push(n, Kind::TooFewPoints { first });
    }
    if let Some(&first) = run.lost_track.first() {
        let n = run.lost_track.len();
        let first = source.name(first);
        diagnostics.push(n, Kind::LostTrack { first });
    }
    if run.frames.len() < 2 {
        // Why, where it is known: the skipped scans' reasons go with the error, not lost.
        let why = diagnostics.as_clause("skipped");
        let n = source.len();
        return Err(PipelineError::Input(if n < 2 {
            format!(
                "{origin}: {n} scan{}, and a motion needs 2{why}; nothing to write",
                if n == 1 { "" } else { "s" }
            )
        } else {
            format!("{origin}: fewer than 2 of its {n} scans could be registered{why}; nothing to write")
        }));
    }
    let mut poses = Vec::with_capacity(run.frames.len());
    let mut covariances = Vec::with_capacity(run.frames.len());
    for f in &run.frames {
        if !poses.is_empty() {
            covariances.push(StampedCovariance {
                t_s: f.t_s,
                covariance: f.covariance,
            });
        }
        poses.push(StampedPose {
            t_s: f.t_s,
            world_from_sensor: f.world_from_sensor,
        });
    }
    Ok(OdometryOutput {
        trajectory: Trajectory { poses },
        covariances,
        diagnostics,
        params,
        scene: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{PointCloud, Vec3};
    use rand::{Rng, SeedableRng};
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// The same box room (10 x 8 x 4 m, the lidar inside) at every scan, counting the reads
    /// of each scan.
    struct CountingRoom {
        scans: usize,
        cloud: PointCloud,
        reads: Vec<AtomicUsize>,
    }

    impl CountingRoom {
        fn new(scans: usize) -> Self {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            let (lo, hi) = (Vec3::new(-4.0, -3.0, -1.5), Vec3::new(6.0, 5.0, 2.5));
            let points = (0..6000)
                .map(|k| {
                    let mut p = Vec3::new(
                        rng.gen_range(lo.x..hi.x),
                        rng.gen_range(lo.y..hi.y),
                        rng.gen_range(lo.z..hi.z),
                    );
                    let axis = k % 3;
                    p[axis] = if rng.gen_bool(0.5) {
                        lo[axis]
                    } else {
                        hi[axis]
                    };
                    p
                })
                .collect();
            Self {
                scans,
                cloud: PointCloud::from_points(points),
                reads: (0..scans).map(|_| AtomicUsize::new(0)).collect(),
            }
        }

        fn reads(&self) -> Vec<usize> {
            self.reads
                .iter()
                .map(|r| r.load(Ordering::SeqCst))
                .collect()
        }
    }

    impl ScanSource for CountingRoom {
        fn len(&self) -> usize {
            self.scans
        }
        fn stamp_s(&self, k: usize) -> f64 {
            k as f64 * 0.1
        }
        fn name(&self, k: usize) -> String {
            format!("scan {k}")
        }
        fn read(&self, k: usize) -> Result<ReadScan, ScanReadError> {
            self.reads[k].fetch_add(1, Ordering::SeqCst);
            Ok(ReadScan {
                cloud: self.cloud.clone(),
                non_finite_dropped: 0,
            })
        }
    }

    /// A ring of `n` points at `radius` around the lidar.
    fn ring(radius: f64, n: usize) -> PointCloud {
        PointCloud::from_points(
            (0..n)
                .map(|i| {
                    let a = i as f64 / n as f64 * std::f64::consts::TAU;
                    Vec3::new(radius * a.cos(), radius * a.sin(), 0.0)
                })
                .collect(),
        )
    }

    /// The fit's line names what it chose: the defaults in an open scene, the map voxel alone
    /// nearer than 5 m, every length in a narrow scene, and that a config's keys won.
    #[test]
    fn the_fit_says_what_it_chose() {
        let said = |radius: f64, params: &OdometryParams| {
            let scene = Scene::of(&[ring(radius, 100)]).expect("a scene");
            describe_fit(&OdometryOutput {
                trajectory: Default::default(),
                covariances: Vec::new(),
                diagnostics: Diagnostics::default(),
                params: params.fitted(&scene),
                scene: Some(scene),
            })
            .expect("a line")
        };
        let d = OdometryParams::default();
        let open = said(8.0, &d);
        assert!(
            open.contains("an open scene: voxels 1 / 0.6 m (the defaults)"),
            "{open}"
        );
        let tunnel = said(4.0, &d);
        assert!(
            tunnel.contains("open but nearer than 5 m: map voxel 0.80 m, scan voxel 0.60 m"),
            "{tunnel}"
        );
        assert!(!tunnel.contains("a config's keys win"), "{tunnel}");
        let narrow = said(1.25, &d);
        assert!(
            narrow.contains("narrower than 2.5 m: voxels 0.40 / 0.30 m"),
            "{narrow}"
        );
        let given = OdometryParams {
            map_voxel_m: 0.5,
            given: vec![lidarcal_odometry::Fitted::MapVoxel],
            ..d
        };
        let kept = said(8.0, &given);
        assert!(
            kept.contains(
                "voxels 0.5 / 0.6 m (the config's where it gave them, else the defaults)"
            ),
            "{kept}"
        );
    }

    /// The scans the scene fit read are not read again by the odometry: on a short sequence
    /// every scan is read once; on a long one only the fit's picks among the first
    /// [`PREFETCH_SPAN`] are spared, and the later picks are read twice rather than held.
    #[test]
    fn the_scans_the_fit_read_are_not_read_again() {
        let params = OdometryParams {
            min_range_m: 0.5,
            ..OdometryParams::default()
        };
        let short = CountingRoom::new(8);
        let out = odometry_of(&short, "room", &params, &mut crate::progress::Silent)
            .expect("odometry of the room");
        assert_eq!(out.trajectory.poses.len(), 8);
        assert_eq!(short.reads(), vec![1; 8]);

        let long = CountingRoom::new(60);
        odometry_of(&long, "room", &params, &mut crate::progress::Silent)
            .expect("odometry of the room");
        let picks = scene::sampled_scans(&long);
        for (k, n) in long.reads().into_iter().enumerate() {
            let want = if picks.contains(&k) && k >= PREFETCH_SPAN {
                2
            } else {
                1
            };
            assert_eq!(n, want, "scan {k}");
        }
        // Without the fit nothing is read ahead.
        let off = CountingRoom::new(8);
        let params = OdometryParams {
            fit_to_scene: false,
            ..params
        };
        odometry_of(&off, "room", &params, &mut crate::progress::Silent).expect("odometry");
        assert_eq!(off.reads(), vec![1; 8]);
    }
}
