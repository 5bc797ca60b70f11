//! A robot driving through a world with several lidars: smooth motion by profile, each lidar's
//! extrinsic, and the scans they take with exact truth.

use crate::lidar::{scan, LidarModel};
use crate::raycast::Caster;
use crate::world::TunnelShape;
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{so3, PointCloud, Pose, Trajectory, Vec3};
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};
use rayon::prelude::*;

/// How the robot moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profile {
    /// Walking: follows the floor with roll and pitch oscillation and a bounce.
    Legged,
    /// A ground vehicle: follows the floor, no oscillation (planar on a flat floor).
    Wheeled,
    /// Carried by hand: large rotations about every axis.
    Handheld,
}

impl Profile {
    /// From a command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Some(match s {
            "legged" => Self::Legged,
            "wheeled" => Self::Wheeled,
            "handheld" => Self::Handheld,
            _ => return None,
        })
    }
}

/// One lidar of the rig.
#[derive(Clone, Debug, PartialEq)]
pub struct RigLidar {
    /// Frame name.
    pub name: String,
    /// `robot_from_lidar`.
    pub robot_from_lidar: Pose,
    /// Model.
    pub model: LidarModel,
}

/// The robot's path through a tunnel at `speed_mps`, with the profile's oscillations.
pub struct Motion<'a> {
    /// The tunnel the robot follows.
    pub shape: &'a TunnelShape,
    /// Forward speed [m/s].
    pub speed_mps: f64,
    /// Profile.
    pub profile: Profile,
    /// Height of the robot frame above the floor [m].
    pub base_height_m: f64,
}

impl Motion<'_> {
    /// `world_from_robot` at time `t` [s] (smooth: sums of sinusoids on the tunnel's floor).
    pub fn pose(&self, t: f64) -> Pose {
        let s = 2.0 + self.speed_mps * t;
        let (st, ahead) = (self.shape.station(s), self.shape.station(s + 0.5));
        let fwd = (ahead.floor_centre - st.floor_centre).normalize();
        let f = Vec3::new(fwd.x as f64, fwd.y as f64, fwd.z as f64);
        let up0 = Vec3::z();
        let left = up0.cross(&f).normalize();
        let up = f.cross(&left);
        let base = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[f, left, up]));
        let (lat, osc) = match self.profile {
            Profile::Legged => (
                0.3 * (0.21 * t).sin(),
                Vec3::new(
                    0.07 * (2.0 * t).sin(),
                    0.05 * (1.7 * t + 0.4).sin(),
                    0.12 * (0.4 * t).sin(),
                ),
            ),
            Profile::Wheeled => (0.2 * (0.15 * t).sin(), Vec3::zeros()),
            Profile::Handheld => (
                0.5 * (0.3 * t).sin(),
                Vec3::new(
                    0.35 * (0.9 * t).sin(),
                    0.3 * (0.7 * t + 1.0).sin(),
                    0.5 * (0.5 * t).sin(),
                ),
            ),
        };
        let bounce = if self.profile == Profile::Legged {
            0.03 * (4.0 * t).sin()
        } else {
            0.0
        };
        let c = st.floor_centre;
        let p = Vec3::new(c.x as f64, c.y as f64, c.z as f64)
            + left * lat
            + up * (self.base_height_m + bounce);
        Pose::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_rotation_matrix(&base) * so3::exp(&osc),
        )
    }
}

/// The scans of one lidar and its true trajectory.
pub struct LidarRun {
    /// The lidar.
    pub lidar: RigLidar,
    /// Scans with their start stamps [s].
    pub scans: Vec<(f64, PointCloud)>,
    /// `world_from_lidar` at each scan's start.
    pub truth: Trajectory,
}

/// Simulate `duration_s` of every lidar of `rig` (scans in parallel; deterministic for a seed).
pub fn simulate(
    caster: &Caster,
    motion: &Motion,
    rig: &[RigLidar],
    duration_s: f64,
    seed: u64,
) -> Vec<LidarRun> {
    rig.iter()
        .enumerate()
        .map(|(l, lidar)| {
            let period = 1.0 / lidar.model.rate_hz;
            let n = (duration_s / period).floor() as usize;
            let scans: Vec<(f64, PointCloud)> = (0..n)
                .into_par_iter()
                .map(|k| {
                    let t0 = k as f64 * period;
                    let at = |t: f64| motion.pose(t) * lidar.robot_from_lidar;
                    (
                        t0,
                        scan(
                            caster,
                            &lidar.model,
                            t0,
                            at,
                            seed ^ ((l as u64) << 32) ^ k as u64,
                        ),
                    )
                })
                .collect();
            let truth = Trajectory {
                poses: scans
                    .iter()
                    .map(|(t, _)| StampedPose {
                        t_s: *t,
                        world_from_sensor: motion.pose(*t) * lidar.robot_from_lidar,
                    })
                    .collect(),
            };
            LidarRun {
                lidar: lidar.clone(),
                scans,
                truth,
            }
        })
        .collect()
}
