//! `truth.json`: every extrinsic of a simulated run (in the result.json schema, parent = the
//! first lidar) and every clock offset, with the config that made it.

use super::config::SimConfig;
use lidarcal_core::result::PoseJson;
use lidarcal_core::{CalibrationResult, Pose};
use lidarcal_sim::rig::RigLidar;
use serde::Serialize;

#[derive(Serialize)]
pub(crate) struct TruthLidar {
    pub(crate) name: String,
    pub(crate) clock_offset_s: f64,
    /// How fast this lidar's clock gains on the first lidar's [ppm]: its offset from it at
    /// time `t` of the run is `extrinsic.time_offset_s + clock_rate_ppm * 1e-6 * t`.
    pub(crate) clock_rate_ppm: f64,
    /// This lidar's own clock jump [ms] at `clock_jump_at_s` of the run (as configured, not
    /// against the first lidar's): `extrinsic.time_offset_s` holds before it.
    pub(crate) clock_jump_ms: f64,
    pub(crate) clock_jump_at_s: f64,
    pub(crate) blocked_fraction: f64,
    pub(crate) trajectory: String,
    pub(crate) scans: String,
    /// The extrinsic at the start of the run.
    pub(crate) extrinsic: CalibrationResult,
    /// Where the mount (this lidar's or the first's) moves during the run: the extrinsic at
    /// any time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) mount: Option<TruthMount>,
}

/// A mount that moves: the extrinsic against the first lidar over the run.
#[derive(Serialize)]
pub(crate) struct TruthMount {
    /// This lidar's step [s of the run], if it has one ...
    pub(crate) shift_at_s: Option<f64>,
    /// ... the extrinsic just before it and from it on (with the creep at that time).
    pub(crate) before_shift: Option<PoseJson>,
    pub(crate) after_shift: Option<PoseJson>,
    /// This lidar's creep [deg/min] about its own axis.
    pub(crate) creep_deg_per_min: f64,
    pub(crate) creep_axis: [f64; 3],
    /// The extrinsic at the end of the run (the mount a calibration should end with).
    pub(crate) at_end: PoseJson,
    /// The extrinsic every [`MOUNT_SAMPLE_S`] of the run, from 0.
    pub(crate) over_time: Vec<TimedPose>,
}

/// truth.json samples a moving mount this often [s].
pub(crate) const MOUNT_SAMPLE_S: f64 = 1.0;

/// An extrinsic at a time of the run.
#[derive(Serialize)]
pub(crate) struct TimedPose {
    pub(crate) t_s: f64,
    #[serde(flatten)]
    pub(crate) pose: PoseJson,
}

/// `pose` in the result schema.
pub(crate) fn pose_json(pose: &Pose) -> PoseJson {
    let q = pose.rotation;
    PoseJson {
        translation_m: pose.translation.vector.into(),
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// Lidar `lidar`'s mount against `parent` over a run of `duration_s`, when either moves.
pub(crate) fn truth_mount(
    parent: &RigLidar,
    lidar: &RigLidar,
    duration_s: f64,
) -> Option<TruthMount> {
    if !parent.mount.moves() && !lidar.mount.moves() {
        return None;
    }
    let at = |t: f64| parent.robot_from_lidar_at(t).inverse() * lidar.robot_from_lidar_at(t);
    let n = (duration_s / MOUNT_SAMPLE_S).floor() as usize;
    let shift_at_s = lidar.mount.shift.map(|s| s.at_s);
    Some(TruthMount {
        shift_at_s,
        before_shift: shift_at_s.map(|t| pose_json(&at((t - 1e-9).max(0.0)))),
        after_shift: shift_at_s.map(|t| pose_json(&at(t))),
        creep_deg_per_min: lidar.mount.creep_rad_per_s.to_degrees() * 60.0,
        creep_axis: lidar.mount.creep_axis.into(),
        at_end: pose_json(&at(duration_s)),
        over_time: (0..=n)
            .map(|k| {
                let t_s = k as f64 * MOUNT_SAMPLE_S;
                TimedPose {
                    t_s,
                    pose: pose_json(&at(t_s)),
                }
            })
            .collect(),
    })
}

#[derive(Serialize)]
pub(crate) struct Truth {
    pub(crate) parent_frame: String,
    pub(crate) lidars: Vec<TruthLidar>,
    pub(crate) config: SimConfig,
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::Vec3;
    use lidarcal_sim::lidar::LidarModel;
    use lidarcal_sim::rig::{MountMotion, MountShift};
    use nalgebra::UnitQuaternion;

    fn lidar(name: &str, mount: MountMotion) -> RigLidar {
        RigLidar {
            name: name.into(),
            robot_from_lidar: lidarcal_core::se3::exp(&lidarcal_core::Vec6::new(
                0.3, 0.0, 0.5, 0.0, 0.1, 0.0,
            )),
            mount,
            model: LidarModel::vlp16(),
        }
    }

    fn angle_deg(a: &PoseJson, b: &PoseJson) -> f64 {
        let q = |p: &PoseJson| {
            let [x, y, z, w] = p.rotation_xyzw;
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
        };
        q(a).angle_to(&q(b)).to_degrees()
    }

    /// A step of 1 deg at 20 s and a creep of 0.5 deg/min: the extrinsic before and after the
    /// step, at the end and every second, as the mount moved.
    #[test]
    fn a_moving_mount_is_in_the_truth_at_every_time() {
        let parent = lidar("a", MountMotion::default());
        let moving = lidar(
            "b",
            MountMotion {
                shift: Some(MountShift {
                    at_s: 20.0,
                    translation_m: Vec3::new(0.01, 0.0, 0.0),
                    rotation: UnitQuaternion::from_scaled_axis(Vec3::z() * 1f64.to_radians()),
                }),
                creep_rad_per_s: 0.5f64.to_radians() / 60.0,
                creep_axis: Vec3::x(),
            },
        );
        assert!(truth_mount(&parent, &parent, 60.0).is_none());
        let m = truth_mount(&parent, &moving, 60.0).unwrap();
        let (before, after) = (m.before_shift.unwrap(), m.after_shift.unwrap());
        // The step's turn with the creep's 20 s of 0.5 deg/min about another axis.
        let step = angle_deg(&before, &after);
        assert!((step - 1.0).abs() < 0.01, "{step}");
        // 1 cm in the robot's frame, seen in the parent's (pitched 0.1 rad).
        let moved: f64 = (0..3)
            .map(|i| (after.translation_m[i] - before.translation_m[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((moved - 0.01).abs() < 1e-9, "{moved}");
        assert_eq!(m.over_time.len(), 61);
        let start = &m.over_time[0].pose;
        assert!(angle_deg(start, &parent_pose()).abs() < 1e-9);
        // From the start to the end: the step and a minute of creep.
        let total = angle_deg(start, &m.at_end);
        assert!(total > 1.0 && total < 1.6, "{total}");
        assert!((m.creep_deg_per_min - 0.5).abs() < 1e-12);
    }

    fn parent_pose() -> PoseJson {
        pose_json(&Pose::identity())
    }
}
