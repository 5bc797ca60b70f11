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

mod combine;
mod read;

pub use combine::student_widening;
pub use read::{MAX_STAMP_GAP_S, PARKED_DEG, PARKED_M};

use crate::diagnostics::Kind;
use crate::error::PipelineError;
use crate::recording::StampSource;
use crate::{Config, Diagnostics};
use combine::{combine, leave_out_outliers};
use lidarcal_core::result::{Observability, UnobservableDirection};
use lidarcal_core::{CalibrationResult, Extrinsic, FramePair, Mat6, PointCloud, Pose, Vec6};
use lidarcal_refine::search_snapshot;
pub(crate) use read::read_scene;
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
    check_inputs(names, scenes, guesses)?;
    let mut diagnostics = Diagnostics::default();
    // Each lidar's matches in every scene, and why a scene gave none.
    let mut matches: Vec<Vec<SceneMatch>> = vec![Vec::new(); names.len() - 1];
    let mut failures: Vec<Vec<String>> = vec![Vec::new(); names.len() - 1];
    for scene in scenes {
        let clouds = read_scene(scene, names, config, &mut diagnostics)?;
        for k in 1..names.len() {
            let guess = guesses.iter().find(|g| g.0 == names[k]).map(|g| &g.1);
            match match_in_scene(scene, (&clouds[0], &clouds[k]), guess, (names, k), config) {
                Ok(m) => matches[k - 1].push(m),
                Err(why) => failures[k - 1].push(why),
            }
        }
    }
    let mut lidars = Vec::new();
    let mut results = Vec::new();
    for k in 1..names.len() {
        let scenes_k = std::mem::take(&mut matches[k - 1]);
        let (lidar, result) = combine_lidar(
            (names, k),
            scenes_k,
            &failures[k - 1],
            config,
            &mut diagnostics,
        )?;
        lidars.push(lidar);
        results.push(result);
    }
    for r in &mut results {
        r.warnings = diagnostics.warnings_only().map(|w| w.message()).collect();
        r.notices = diagnostics.notices().map(|w| w.message()).collect();
    }
    Ok(SnapshotCalibration {
        names: names.to_vec(),
        lidars,
        results,
        diagnostics,
    })
}

/// The names, scenes and guesses are usable: two or more lidars, each its own word, a scene,
/// and guesses only for lidars other than the reference.
fn check_inputs(
    names: &[String],
    scenes: &[SnapshotScene],
    guesses: &[(String, Pose)],
) -> Result<(), PipelineError> {
    if names.len() < 2 {
        return Err(PipelineError::Input(format!(
            "a snapshot calibration needs at least two lidars; got {}",
            names.len()
        )));
    }
    for (k, name) in names.iter().enumerate() {
        lidarcal_core::check_name(name)?;
        if names[..k].contains(name) {
            return Err(PipelineError::Input(format!(
                "two lidars are named '{name}': each lidar needs its own name"
            )));
        }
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
    Ok(())
}

/// Lidar `k`'s match in `scene` against the reference's scan, or why there is none.
fn match_in_scene(
    scene: &SnapshotScene,
    (reference, cloud): (&PointCloud, &PointCloud),
    guess: Option<&Pose>,
    (names, k): (&[String], usize),
    config: &Config,
) -> Result<SceneMatch, String> {
    match search_snapshot(reference, cloud, guess, &config.odometry, &config.refine) {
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
            Ok(SceneMatch {
                scene: scene.label.clone(),
                a_from_b: s.best.a_from_b,
                matched_fraction: best,
                runner_up_fraction: runner,
                left_out,
            })
        }
        Some(s) => Err(format!(
            "{}: at best {:.1}% of {}'s points lie on {}'s surfaces (need {:.0}%)",
            scene.label,
            100.0 * s.best.matched_fraction(),
            names[k],
            names[0],
            100.0 * MIN_MATCHED_FRACTION
        )),
        None => Err(format!(
            "{}: {}'s scan registered into {}'s from no orientation",
            scene.label, names[k], names[0]
        )),
    }
}

/// Lidar `k`'s estimate from its scenes' matches: outlying scenes left out (with warnings),
/// the rest combined; an error when no scene is left.
fn combine_lidar(
    (names, k): (&[String], usize),
    mut scenes_k: Vec<SceneMatch>,
    failures: &[String],
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<(SnapshotLidar, CalibrationResult), PipelineError> {
    for f in failures {
        let kind = Kind::SceneUnmatched {
            lidar: names[k].clone(),
            failure: f.clone(),
        };
        diagnostics.push(1, kind);
    }
    leave_out_outliers(&mut scenes_k);
    for s in scenes_k.iter().filter(|s| s.left_out.is_some()) {
        let kind = Kind::SceneLeftOut {
            lidar: names[k].clone(),
            scene: s.scene.clone(),
            why: s.left_out.clone().unwrap_or_default(),
        };
        diagnostics.push(1, kind);
    }
    let kept: Vec<&SceneMatch> = scenes_k.iter().filter(|s| s.left_out.is_none()).collect();
    if kept.is_empty() {
        let mut why: Vec<String> = failures.to_vec();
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
            let kind = Kind::ScenesApart {
                lidar: names[k].clone(),
                cm: 100.0 * t,
                deg: r,
                limits: (100.0 * SCENE_OUTLIER_M, SCENE_OUTLIER_DEG),
            };
            diagnostics.push(2, kind);
        }
    }
    let (a_from_b, covariance) = combine(&kept, config);
    if covariance.is_none() {
        let kind = Kind::NoUncertaintyStated {
            lidar: names[k].clone(),
            scenes: kept.len(),
            needed: MIN_SCENES_FOR_COVARIANCE,
        };
        diagnostics.push(1, kind);
    }
    let result = result_of(&names[0], &names[k], &a_from_b, covariance.as_ref(), &kept);
    let lidar = SnapshotLidar {
        name: names[k].clone(),
        scenes: scenes_k,
        a_from_b,
        covariance,
    };
    Ok((lidar, result))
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
