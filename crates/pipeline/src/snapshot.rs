//! A parked rig's extrinsics from snapshots: in each scene, one scan per lidar taken at the
//! same time, the other lidars' scans registered into the reference's by a search over every
//! orientation ([`lidarcal_refine::search_snapshot`]), then the scenes combined.
//!
//! The motion-based pipeline ([`crate::rig`]) needs the rig to move; a rig parked in front
//! of structure needs the lidars to see common surfaces instead. One snapshot's match states
//! no honest uncertainty of its own (its clustered covariance was about ten times too small
//! on PJLab's parked car), so the uncertainty is the scenes' spread: with three or more
//! scenes each axis's variance of the mean is their sample variance over their number,
//! widened for the few degrees of freedom ([`student_widening`]), with the refinement's
//! systematic floors (`refine.systematic_*`) added; with fewer, none is stated. The clock offset is not measured by a snapshot.

use crate::error::PipelineError;
use crate::recording::{BagScans, StampSource};
use crate::{Config, Diagnostics};
use lidarcal_core::result::{Observability, UnobservableDirection};
use lidarcal_core::{se3, CalibrationResult, Extrinsic, FramePair, Mat6, PointCloud, Pose, Vec6};
use lidarcal_odometry::ScanSource;
use lidarcal_refine::search_snapshot;
use std::path::PathBuf;

/// One scene: a scan of every lidar, in the order of the names.
#[derive(Clone, Debug)]
pub struct SnapshotScene {
    /// How the scene is named in messages (its folder).
    pub label: String,
    /// One scan per lidar.
    pub scans: Vec<SnapshotScan>,
}

/// Where a lidar's scan of a scene comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum SnapshotScan {
    /// A scan file (PCD, PLY, KITTI `.bin`).
    File(PathBuf),
    /// A point-cloud topic of a recording (ROS1 bag, MCAP, ROS2 db3 or bag folder): the
    /// reference's middle message, the others' nearest to it in time.
    Topic {
        /// The recording.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Which stamp its messages carry.
        stamps: StampSource,
    },
}

/// A recorded scan whose stamp lies farther than this from the reference's is named [s]
/// (a parked rig's scans may be apart; a rig that moved between them is not parked).
pub const MAX_STAMP_GAP_S: f64 = 0.5;

/// One lidar's match in one scene.
#[derive(Clone, Debug)]
pub struct SceneMatch {
    /// The scene's label.
    pub scene: String,
    /// The lidar in the reference's frame, from this scene.
    pub a_from_b: Pose,
    /// Share of the lidar's (downsampled) points on the reference's surfaces.
    pub matched_fraction: f64,
    /// The same for the best match of another basin, if any.
    pub runner_up_fraction: Option<f64>,
    /// Why the scene was left out of the combined estimate, if it was.
    pub left_out: Option<String>,
}

/// One lidar of the rig.
#[derive(Clone, Debug)]
pub struct SnapshotLidar {
    /// Its frame name.
    pub name: String,
    /// Its matches, one per scene that registered.
    pub scenes: Vec<SceneMatch>,
    /// The scenes combined.
    pub a_from_b: Pose,
    /// Covariance of `a_from_b` (x y z rx ry rz, right perturbation), from three or more
    /// scenes.
    pub covariance: Option<Mat6>,
}

/// What [`calibrate_snapshots`] found.
#[derive(Clone, Debug)]
pub struct SnapshotCalibration {
    /// The lidars' names, the reference first.
    pub names: Vec<String>,
    /// Every lidar but the reference.
    pub lidars: Vec<SnapshotLidar>,
    /// The same in the `result.json` schema.
    pub results: Vec<CalibrationResult>,
    /// What was skipped or doubted.
    pub diagnostics: Diagnostics,
}

/// The fewest of the other lidar's points that must lie on the reference's surfaces.
pub const MIN_MATCHED_FRACTION: f64 = 0.05;
/// A runner-up matching at least this share of the best's points makes a scene ambiguous.
pub const AMBIGUOUS_SHARE: f64 = 0.9;
/// A scene whose estimate lies farther than this from the scenes' medoid is left out [m].
pub const SCENE_OUTLIER_M: f64 = 0.1;
/// See [`SCENE_OUTLIER_M`] [deg].
pub const SCENE_OUTLIER_DEG: f64 = 1.0;
/// Scenes needed for a stated covariance.
pub const MIN_SCENES_FOR_COVARIANCE: usize = 3;

/// Calibrate every lidar of `names` but the first (the reference) from `scenes`; `guesses`
/// (optional, by name) give a lidar's first guess in the reference's frame, whose
/// translation the search starts from (without one: the reference's origin, within about
/// half a metre).
pub fn calibrate_snapshots(
    names: &[String],
    scenes: &[SnapshotScene],
    guesses: &[(String, Pose)],
    config: &Config,
) -> Result<SnapshotCalibration, PipelineError> {
    config.validate()?;
    if names.len() < 2 {
        return Err(PipelineError::Input(format!(
            "a snapshot calibration needs at least two lidars; got {}",
            names.len()
        )));
    }
    if scenes.is_empty() {
        return Err(PipelineError::Input(
            "no scenes: give one scan per lidar (--lidar NAME=FILE) or folders of them (--scene DIR)".into(),
        ));
    }
    for (name, _) in guesses {
        if !names[1..].contains(name) {
            return Err(PipelineError::Input(format!(
                "--guess {name}=...: no lidar other than the reference is named '{name}'"
            )));
        }
    }
    let mut diagnostics = Diagnostics::default();
    let mut matches: Vec<Vec<SceneMatch>> = vec![Vec::new(); names.len() - 1];
    let mut failures: Vec<Vec<String>> = vec![Vec::new(); names.len() - 1];
    for scene in scenes {
        let clouds = read_scene(scene, names, config, &mut diagnostics)?;
        for k in 1..names.len() {
            let guess = guesses.iter().find(|g| g.0 == names[k]).map(|g| &g.1);
            match search_snapshot(
                &clouds[0],
                &clouds[k],
                guess,
                &config.odometry,
                &config.refine,
            ) {
                Some(s) if s.best.matched_fraction() >= MIN_MATCHED_FRACTION => {
                    let runner = s.runner_up.as_ref().map(|r| r.matched_fraction());
                    let best = s.best.matched_fraction();
                    let left_out = runner.filter(|r| *r >= AMBIGUOUS_SHARE * best).map(|r| {
                        format!(
                            "ambiguous: another pose matches {:.0}% of the points against the best's {:.0}% (a symmetric scene)",
                            100.0 * r,
                            100.0 * best
                        )
                    });
                    matches[k - 1].push(SceneMatch {
                        scene: scene.label.clone(),
                        a_from_b: s.best.a_from_b,
                        matched_fraction: best,
                        runner_up_fraction: runner,
                        left_out,
                    });
                }
                Some(s) => failures[k - 1].push(format!(
                    "{}: at best {:.1}% of {}'s points lie on {}'s surfaces (need {:.0}%)",
                    scene.label,
                    100.0 * s.best.matched_fraction(),
                    names[k],
                    names[0],
                    100.0 * MIN_MATCHED_FRACTION
                )),
                None => failures[k - 1].push(format!(
                    "{}: {}'s scan registered into {}'s from no orientation",
                    scene.label, names[k], names[0]
                )),
            }
        }
    }
    let mut lidars = Vec::new();
    let mut results = Vec::new();
    for k in 1..names.len() {
        let mut scenes_k = std::mem::take(&mut matches[k - 1]);
        for f in &failures[k - 1] {
            diagnostics.warn(1, format!("{}'s estimate leaves out scene {f}", names[k]));
        }
        leave_out_outliers(&mut scenes_k);
        for s in scenes_k.iter().filter(|s| s.left_out.is_some()) {
            diagnostics.warn(
                1,
                format!(
                    "scene {} left out of {}'s estimate: {}",
                    s.scene,
                    names[k],
                    s.left_out.as_deref().unwrap_or("")
                ),
            );
        }
        let kept: Vec<&SceneMatch> = scenes_k.iter().filter(|s| s.left_out.is_none()).collect();
        if kept.is_empty() {
            let mut why: Vec<String> = failures[k - 1].clone();
            why.extend(
                scenes_k
                    .iter()
                    .filter_map(|s| s.left_out.as_ref().map(|w| format!("{}: {w}", s.scene))),
            );
            return Err(PipelineError::Input(format!(
                "no scene gives {}'s pose in {}'s frame ({}): the lidars must see common surfaces at the same time; a guess (--guess {}=x,y,z,roll,pitch,yaw) helps when they sit more than half a metre from where the search starts",
                names[k],
                names[0],
                why.join("; "),
                names[k]
            )));
        }
        if let [x, y] = kept.as_slice() {
            let d = x.a_from_b.inverse() * y.a_from_b;
            let (t, r) = (d.translation.vector.norm(), d.rotation.angle().to_degrees());
            if t > SCENE_OUTLIER_M || r > SCENE_OUTLIER_DEG {
                diagnostics.warn(
                    2,
                    format!(
                        "{}: the two scenes' estimates are {:.1} cm / {:.2} deg apart (limits {} cm, {} deg): one of them may have matched another pose; a third scene would tell which",
                        names[k],
                        100.0 * t,
                        r,
                        100.0 * SCENE_OUTLIER_M,
                        SCENE_OUTLIER_DEG
                    ),
                );
            }
        }
        let (a_from_b, covariance) = combine(&kept, config);
        if covariance.is_none() {
            diagnostics.warn(
                1,
                format!(
                    "{}: no uncertainty is stated: {} scene{} entered the estimate, and {MIN_SCENES_FOR_COVARIANCE} or more measure it by their spread (the match's own covariance is about ten times too small), and with one scene a match in a wrong basin cannot be told from the right one",
                    names[k],
                    kept.len(),
                    if kept.len() == 1 { "" } else { "s" }
                ),
            );
        }
        results.push(result_of(
            &names[0],
            &names[k],
            &a_from_b,
            covariance.as_ref(),
            &kept,
        ));
        lidars.push(SnapshotLidar {
            name: names[k].clone(),
            scenes: scenes_k,
            a_from_b,
            covariance,
        });
    }
    for r in &mut results {
        r.warnings = diagnostics.iter().map(|w| w.message.clone()).collect();
    }
    Ok(SnapshotCalibration {
        names: names.to_vec(),
        lidars,
        results,
        diagnostics,
    })
}

/// The pose of x, y, z [m] and roll, pitch, yaw [deg] (R = Rz(yaw) Ry(pitch) Rx(roll), as
/// `rotation_rpy_deg` of the results states it).
pub fn pose_from_xyz_rpy_deg(v: [f64; 6]) -> Pose {
    Pose::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        nalgebra::UnitQuaternion::from_euler_angles(
            v[3].to_radians(),
            v[4].to_radians(),
            v[5].to_radians(),
        ),
    )
}

/// Every lidar's scan of `scene`, its fixes counted in `diagnostics`; an empty scan is an
/// error. A recorded reference gives its middle message; another recorded lidar the message
/// nearest to the reference's stamp.
fn read_scene(
    scene: &SnapshotScene,
    names: &[String],
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<Vec<PointCloud>, PipelineError> {
    let mut clouds = Vec::new();
    let mut reference_stamp: Option<f64> = None;
    for (k, scan) in scene.scans.iter().enumerate() {
        let (cloud, dropped, origin) = match scan {
            SnapshotScan::File(path) => {
                let (cloud, report) = lidarcal_io::pointcloud::read_scan(path)?;
                (cloud, report.non_finite_dropped, path.display().to_string())
            }
            SnapshotScan::Topic {
                path,
                topic,
                stamps,
            } => {
                let (cloud, dropped, origin, stamp) =
                    recorded_scan(path, topic, *stamps, reference_stamp, diagnostics)?;
                if k == 0 {
                    check_parked(path, topic, *stamps, stamp, &cloud, config, diagnostics);
                }
                match reference_stamp {
                    None if k == 0 => reference_stamp = Some(stamp),
                    Some(t) if (stamp - t).abs() > MAX_STAMP_GAP_S => diagnostics.warn(
                        1,
                        format!(
                            "{origin}: {}'s nearest scan is {:.2} s from {}'s: the rig must stand still between them",
                            names[k],
                            (stamp - t).abs(),
                            names[0]
                        ),
                    ),
                    _ => {}
                }
                (cloud, dropped, origin)
            }
        };
        if dropped > 0 {
            diagnostics.warn(
                dropped,
                format!("{origin}: {dropped} points with NaN or infinite coordinates dropped"),
            );
        }
        if cloud.points.is_empty() {
            return Err(PipelineError::Input(format!(
                "{origin}: the scan holds no finite point"
            )));
        }
        clouds.push(cloud);
    }
    Ok(clouds)
}

/// A rig that moves during the recording is not parked: the reference's next scan after the
/// one taken (the one before, at the end) is registered into it, and a motion above [`PARKED_M`] / [`PARKED_DEG`] is
/// named (the other lidars' scans were taken at other instants).
fn check_parked(
    path: &std::path::Path,
    topic: &str,
    stamps: StampSource,
    stamp: f64,
    cloud: &PointCloud,
    config: &Config,
    diagnostics: &mut Diagnostics,
) {
    let Ok(source) = BagScans::open(path, topic, stamps) else {
        return;
    };
    // The next scan, or the one before the last.
    let Some(next) = (0..source.len())
        .find(|&i| source.stamp_s(i) > stamp)
        .or_else(|| (0..source.len()).rev().find(|&i| source.stamp_s(i) < stamp))
    else {
        return;
    };
    let Ok(read) = source.read(next) else {
        return;
    };
    let Some(m) = lidarcal_refine::register_snapshot(
        cloud,
        &read.cloud,
        &Pose::identity(),
        &config.odometry,
        &config.refine,
    ) else {
        return;
    };
    let (t, r) = (
        m.a_from_b.translation.vector.norm(),
        m.a_from_b.rotation.angle().to_degrees(),
    );
    if t > PARKED_M || r > PARKED_DEG {
        diagnostics.warn(
            1,
            format!(
                "{}:{topic}: the rig moved {:.1} cm / {:.2} deg in {:.3} s between two of its scans: a snapshot needs it parked, and the lidars' scans of other instants are then apart by the motion (calibrate the recording instead: lidarcal calibrate)",
                path.display(),
                100.0 * t,
                r,
                (source.stamp_s(next) - stamp).abs()
            ),
        );
    }
}

/// A reference lidar that moved more than this between two scans is not parked [m].
pub const PARKED_M: f64 = 0.01;
/// See [`PARKED_M`] [deg].
pub const PARKED_DEG: f64 = 0.1;

/// The scan of `topic` nearest to `near` (its middle one without): the cloud, its dropped
/// points, its name in messages and its stamp.
fn recorded_scan(
    path: &std::path::Path,
    topic: &str,
    stamps: StampSource,
    near: Option<f64>,
    diagnostics: &mut Diagnostics,
) -> Result<(PointCloud, usize, String, f64), PipelineError> {
    let source = BagScans::open(path, topic, stamps)?;
    diagnostics.append(source.diagnostics.clone());
    if source.is_empty() {
        return Err(PipelineError::Input(format!(
            "{}:{topic}: no point-cloud message to take a scan from",
            path.display()
        )));
    }
    let pick = match near {
        None => source.len() / 2,
        Some(t) => (0..source.len())
            .min_by(|a, b| {
                (source.stamp_s(*a) - t)
                    .abs()
                    .total_cmp(&(source.stamp_s(*b) - t).abs())
            })
            .unwrap_or(0),
    };
    let stamp = source.stamp_s(pick);
    let origin = format!(
        "{}:{topic} (message {} of {}, at {stamp:.3} s)",
        path.display(),
        pick + 1,
        source.len()
    );
    let read = source
        .read(pick)
        .map_err(|e| PipelineError::Input(format!("{origin}: {e}")))?;
    Ok((read.cloud, read.non_finite_dropped, origin, stamp))
}

/// Leave out the scenes farther than [`SCENE_OUTLIER_M`] / [`SCENE_OUTLIER_DEG`] from the
/// medoid of the unambiguous ones (a scene whose match fell into another basin).
fn leave_out_outliers(scenes: &mut [SceneMatch]) {
    let kept: Vec<usize> = (0..scenes.len())
        .filter(|&i| scenes[i].left_out.is_none())
        .collect();
    if kept.len() < 3 {
        return;
    }
    let gap = |a: &Pose, b: &Pose| {
        let d = a.inverse() * b;
        (d.translation.vector.norm(), d.rotation.angle().to_degrees())
    };
    let cost = |i: usize| {
        kept.iter()
            .map(|&j| {
                let (t, r) = gap(&scenes[i].a_from_b, &scenes[j].a_from_b);
                t / SCENE_OUTLIER_M + r / SCENE_OUTLIER_DEG
            })
            .sum::<f64>()
    };
    let medoid = *kept
        .iter()
        .min_by(|a, b| cost(**a).total_cmp(&cost(**b)))
        .unwrap_or(&kept[0]);
    let centre = scenes[medoid].a_from_b;
    for &i in &kept {
        let (t, r) = gap(&centre, &scenes[i].a_from_b);
        if t > SCENE_OUTLIER_M || r > SCENE_OUTLIER_DEG {
            scenes[i].left_out = Some(format!(
                "{:.1} cm / {:.2} deg from the other scenes' estimates (limits {} cm, {} deg): its match found another pose",
                100.0 * t,
                r,
                100.0 * SCENE_OUTLIER_M,
                SCENE_OUTLIER_DEG
            ));
        }
    }
}

/// The scenes' mean on SE(3) and, from [`MIN_SCENES_FOR_COVARIANCE`] scenes, the covariance
/// of the mean: each axis's sample variance over the number of scenes, plus the refinement's
/// systematic floors.
fn combine(kept: &[&SceneMatch], config: &Config) -> (Pose, Option<Mat6>) {
    let mut mean = kept[0].a_from_b;
    for _ in 0..10 {
        let step: Vec6 = kept
            .iter()
            .map(|s| se3::log(&(mean.inverse() * s.a_from_b)))
            .sum::<Vec6>()
            / kept.len() as f64;
        mean *= se3::exp(&step);
        if step.norm() < 1e-12 {
            break;
        }
    }
    let n = kept.len();
    if n < MIN_SCENES_FOR_COVARIANCE {
        return (mean, None);
    }
    let deviations: Vec<Vec6> = kept
        .iter()
        .map(|s| se3::log(&(mean.inverse() * s.a_from_b)))
        .collect();
    let r = &config.refine;
    let floors = [
        r.systematic_translation_m.powi(2),
        r.systematic_translation_m.powi(2),
        r.systematic_translation_m.powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
    ];
    let widen = student_widening(n - 1).powi(2);
    let mut covariance = Mat6::zeros();
    for (j, floor) in floors.iter().enumerate() {
        let var = deviations.iter().map(|d| d[j] * d[j]).sum::<f64>() / (n - 1) as f64;
        covariance[(j, j)] = widen * var / n as f64 + floor;
    }
    (mean, Some(covariance))
}

/// The factor on a standard deviation estimated with `dof` degrees of freedom that makes
/// +-1.96 of it cover 95%, as Student's t interval does: `t(0.975, dof) / 1.96` (2.2 for
/// three scenes, 1.4 for five, 1.04 for thirty-one). A spread of three scenes is itself
/// uncertain by about half.
pub fn student_widening(dof: usize) -> f64 {
    const T975: [(usize, f64); 13] = [
        (2, 4.303),
        (3, 3.182),
        (4, 2.776),
        (5, 2.571),
        (6, 2.447),
        (7, 2.365),
        (8, 2.306),
        (9, 2.262),
        (10, 2.228),
        (12, 2.179),
        (15, 2.131),
        (20, 2.086),
        (30, 2.042),
    ];
    let t = match T975.iter().position(|(d, _)| *d >= dof) {
        Some(0) => T975[0].1,
        Some(k) => {
            // Linear in 1/dof between the table's neighbours.
            let ((d0, t0), (d1, t1)) = (T975[k - 1], T975[k]);
            let (x0, x1, x) = (1.0 / d0 as f64, 1.0 / d1 as f64, 1.0 / dof as f64);
            t0 + (t1 - t0) * (x - x0) / (x1 - x0)
        }
        None => {
            // Beyond 30: towards the normal's 1.96 as 1/dof.
            let (d0, t0) = T975[T975.len() - 1];
            1.96 + (t0 - 1.96) * d0 as f64 / dof as f64
        }
    };
    t / 1.96
}

/// One lidar in the `result.json` schema: the clock offset flagged as not measured; without
/// a covariance, [`lidarcal_core::UNKNOWN_VARIANCE`] on its diagonal.
fn result_of(
    reference: &str,
    name: &str,
    a_from_b: &Pose,
    covariance: Option<&Mat6>,
    kept: &[&SceneMatch],
) -> CalibrationResult {
    let frames = FramePair::new(reference, name);
    let extrinsic = Extrinsic {
        frames: frames.clone(),
        parent_from_child: *a_from_b,
        covariance: covariance
            .copied()
            .unwrap_or_else(|| Mat6::identity() * lidarcal_core::UNKNOWN_VARIANCE),
        time_offset_s: 0.0,
    };
    let mut res = CalibrationResult::from_extrinsic(&extrinsic, "snapshot");
    // Not measured: held at 0 with an unknown variance, and named so.
    res.set_time_offset(0.0, lidarcal_core::UNKNOWN_VARIANCE, &Vec6::zeros());
    let unobservable = vec![UnobservableDirection {
        direction: [0.0; 6],
        frame: name.to_string(),
        perturbation: [0.0; 6],
        label: crate::result::TIME_OFFSET_LABEL.into(),
        reason: format!(
            "a snapshot does not measure the clock offset ({} scene{} of a parked rig)",
            kept.len(),
            if kept.len() == 1 { "" } else { "s" }
        ),
    }];
    res.observability = Observability {
        degenerate: false,
        unobservable,
        information_eigenvalues: [0.0; 6],
    };
    res
}

#[cfg(test)]
mod tests {
    use super::student_widening;

    #[test]
    fn the_widening_follows_students_t() {
        assert!((student_widening(2) - 4.303 / 1.96).abs() < 1e-12);
        assert!((student_widening(10) - 2.228 / 1.96).abs() < 1e-12);
        assert!((student_widening(11) - student_widening(10)) < 0.0);
        assert!(student_widening(11) > student_widening(12));
        assert!((student_widening(60) - (1.96 + 0.082 / 2.0) / 1.96).abs() < 1e-12);
        assert!(student_widening(100_000) > 1.0 && student_widening(100_000) < 1.0001);
    }
}
