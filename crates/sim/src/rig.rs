//! A robot driving through a world with several lidars: smooth motion by profile, each lidar's
//! extrinsic, and the scans they take with exact truth.

use crate::lidar::{scan_mounted, Body, LidarModel, Mount};
use crate::raycast::Caster;
use crate::world::TunnelShape;
use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{so3, PointCloud, Pose, Trajectory, Vec3};
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};
use rayon::prelude::*;

/// How the robot moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Profile {
    /// Walking: weaves along the floor with roll and pitch oscillation, yaw sway and a bounce.
    Legged,
    /// A ground vehicle: slaloms on the floor, no oscillation (planar on a flat floor).
    Wheeled,
    /// Carried by hand: large rotations about every axis.
    Handheld,
    /// Figure eights along the way over ramps: yaw swings of +-30 deg with pitch, roll and
    /// height changes, exciting every axis.
    Figure8Ramp,
    /// Standing still at the start (a parked rig, for `lidarcal snapshot`; no motion for the
    /// hand-eye calibration to use).
    Parked,
    /// Driving straight along the centreline at a steady speed, as a car leaves its depot:
    /// level, with gentle steering corrections of a few centimetres (yaw within about half a
    /// degree), so that the motion determines little of the extrinsic and the lidars' overlap
    /// has to.
    Straight,
}

impl Profile {
    /// From a command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Some(match s {
            "legged" => Self::Legged,
            "wheeled" => Self::Wheeled,
            "handheld" => Self::Handheld,
            "figure8-ramp" => Self::Figure8Ramp,
            "parked" => Self::Parked,
            "straight" => Self::Straight,
            _ => return None,
        })
    }
}

/// One lidar of the rig.
#[derive(Clone, Debug, PartialEq)]
pub struct RigLidar {
    /// Frame name.
    pub name: String,
    /// `robot_from_lidar` at the start of the run.
    pub robot_from_lidar: Pose,
    /// How the mount moves during the run (see [`RigLidar::robot_from_lidar_at`]).
    pub mount: MountMotion,
    /// Model.
    pub model: LidarModel,
}

/// How a lidar's mount moves during a run: a step (a bracket knocked in a doorway, a lidar
/// re-seated) and a slow turn (a mount that creeps as it warms). None by default.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MountMotion {
    /// The step, at this time of the run [s], with its translation and rotation.
    pub shift: Option<MountShift>,
    /// The slow turn's rate [rad/s] (from the start of the run) ...
    pub creep_rad_per_s: f64,
    /// ... about this unit axis of the lidar's own frame.
    pub creep_axis: Vec3,
}

/// A step of the mount at `at_s`: the lidar moves by `translation_m` (in the robot's frame)
/// and turns in place by `rotation` (about its own axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MountShift {
    /// When [s of the run].
    pub at_s: f64,
    /// Where the lidar moves, in the robot's frame [m].
    pub translation_m: Vec3,
    /// How it turns about its own axes: the rotation `lidar_before_from_lidar_after`.
    pub rotation: UnitQuaternion<f64>,
}

impl MountMotion {
    /// Whether the mount moves at all.
    pub fn moves(&self) -> bool {
        self.shift.is_some() || self.creep_rad_per_s != 0.0
    }
}

impl RigLidar {
    /// `robot_from_lidar` at time `t` of the run: the start's, turned by the creep so far
    /// (about the lidar's own axis) and, from the step's time on, moved and turned by it.
    pub fn robot_from_lidar_at(&self, t: f64) -> Pose {
        let m = &self.mount;
        let mut translation = self.robot_from_lidar.translation.vector;
        let mut rotation = self.robot_from_lidar.rotation;
        if let Some(s) = m.shift.filter(|s| t >= s.at_s) {
            translation += s.translation_m;
            rotation *= s.rotation;
        }
        if m.creep_rad_per_s != 0.0 {
            rotation *= UnitQuaternion::from_scaled_axis(m.creep_axis * (m.creep_rad_per_s * t));
        }
        Pose::from_parts(Translation3::from(translation), rotation)
    }
}

/// The ground a robot follows: a floor centreline with a horizontal frame at every arc length.
pub trait Ground: Sync {
    /// Floor centre, unit forward (horizontal) and unit left at arc length `s` [m].
    fn frame(&self, s: f64) -> (Vec3, Vec3, Vec3);
    /// How far from the centreline the robot may stray [m].
    fn free_half_width_m(&self) -> f64;
}

fn v64(v: glam::Vec3A) -> Vec3 {
    Vec3::new(v.x as f64, v.y as f64, v.z as f64)
}

impl Ground for TunnelShape {
    fn frame(&self, s: f64) -> (Vec3, Vec3, Vec3) {
        let st = self.station(s);
        (v64(st.floor_centre), v64(st.forward), v64(st.left))
    }
    fn free_half_width_m(&self) -> f64 {
        TunnelShape::free_half_width_m(self)
    }
}

/// The straight centreline of a flat hall along x (see [`crate::world::World::hall`]).
pub struct HallGround {
    /// Free half-width either side of the centreline [m].
    pub free_half_width_m: f64,
}

impl Ground for HallGround {
    fn frame(&self, s: f64) -> (Vec3, Vec3, Vec3) {
        (Vec3::new(s, 0.0, 0.0), Vec3::x(), Vec3::y())
    }
    fn free_half_width_m(&self) -> f64 {
        self.free_half_width_m
    }
}

/// The robot's path over a ground at `speed_mps`, with the profile's oscillations.
pub struct Motion<'a> {
    /// The ground the robot follows.
    pub ground: &'a dyn Ground,
    /// Mean forward speed [m/s].
    pub speed_mps: f64,
    /// Profile.
    pub profile: Profile,
    /// Height of the robot frame above the floor [m].
    pub base_height_m: f64,
}

/// Sinusoid `a sin(w t + p)`.
fn sine(a: f64, w: f64, p: f64, t: f64) -> f64 {
    a * (w * t + p).sin()
}

impl Motion<'_> {
    /// Arc length along the ground and lateral offset at `t` (the track the robot steers).
    fn track(&self, t: f64) -> (f64, f64) {
        let free = self.ground.free_half_width_m();
        let v = self.speed_mps;
        match self.profile {
            Profile::Legged => (2.0 + v * t, (0.8f64).min(free) * (0.25 * t).sin()),
            // Two incommensurate weaves, as a driver steers: one sinusoid would repeat every
            // 31 s and mirror itself every half period, which a lidar turned by 180 deg fits
            // as well (the calibration rightly refuses such a recording, see
            // `lidarcal_pipeline::calibrate` on repeating motion).
            Profile::Wheeled => (
                2.0 + v * t,
                (1.0f64).min(free) * (0.65 * (0.2 * t).sin() + 0.35 * (0.53 * t + 1.1).sin()),
            ),
            Profile::Handheld => (2.0 + v * t, (0.5f64).min(free) * (0.3 * t).sin()),
            Profile::Parked => (2.0, 0.0),
            // Corrections a driver makes: two slow incommensurate drifts of a few centimetres
            // (their heading changes stay within about half a degree at 1 m/s).
            Profile::Straight => (
                2.0 + v * t,
                (0.05f64).min(free) * (0.6 * (0.21 * t + 0.4).sin() + 0.4 * (0.47 * t).sin()),
            ),
            Profile::Figure8Ramp => {
                // A lemniscate riding on the forward motion; the forward speed stays positive.
                let w = 0.5;
                let a = free.min(1.2);
                (
                    2.0 + v * t + 0.35 * v / w * (2.0 * w * t).sin(),
                    a * (w * t).sin(),
                )
            }
        }
    }

    fn track_point(&self, t: f64) -> Vec3 {
        let (s, lat) = self.track(t);
        let (c, _, left) = self.ground.frame(s);
        c + left * lat
    }

    /// `world_from_robot` at time `t` [s]: smooth (sums of sinusoids over a smooth floor),
    /// heading along the track's velocity.
    pub fn pose(&self, t: f64) -> Pose {
        let h = 0.02;
        let p = self.track_point(t);
        let f = match self.profile {
            // No velocity to head along: the floor's forward direction.
            Profile::Parked => self.ground.frame(self.track(t).0).1,
            _ => (self.track_point(t + h) - self.track_point(t - h)).normalize(),
        };
        let left = Vec3::z().cross(&f).normalize();
        let up = f.cross(&left);
        let base = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[f, left, up]));
        // Body rotation (roll, pitch, yaw about the track frame) and height above the floor.
        let (osc, lift) = match self.profile {
            Profile::Legged => (
                Vec3::new(
                    sine(0.10, 1.3, 0.0, t),
                    sine(0.08, 1.1, 0.4, t),
                    sine(0.20, 0.45, 1.0, t),
                ),
                sine(0.03, 4.0, 0.0, t),
            ),
            Profile::Wheeled | Profile::Parked | Profile::Straight => (Vec3::zeros(), 0.0),
            Profile::Handheld => (
                Vec3::new(
                    sine(0.35, 0.9, 0.0, t),
                    sine(0.3, 0.7, 1.0, t),
                    sine(0.5, 0.5, 0.0, t),
                ),
                sine(0.1, 0.8, 0.3, t),
            ),
            Profile::Figure8Ramp => (
                Vec3::new(sine(0.12, 0.7, 1.0, t), sine(0.15, 0.5, 0.0, t), 0.0),
                sine(0.25, 0.5, 1.5, t),
            ),
        };
        let p = p + up * (self.base_height_m + lift);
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

/// Simulate `duration_s` of every lidar of `rig` in memory (see [`simulate_each`]).
pub fn simulate(
    caster: &Caster,
    motion: &Motion,
    rig: &[RigLidar],
    body: &Body,
    duration_s: f64,
    seed: u64,
) -> Vec<LidarRun> {
    let mut scans: Vec<Vec<(f64, PointCloud)>> = vec![Vec::new(); rig.len()];
    let truth = simulate_each(
        caster,
        motion,
        rig,
        body,
        duration_s,
        seed,
        &mut |l, t0, cloud| {
            scans[l].push((t0, cloud));
            Ok::<(), std::convert::Infallible>(())
        },
    );
    let Ok(truth) = truth;
    rig.iter()
        .zip(scans)
        .zip(truth)
        .map(|((lidar, scans), truth)| LidarRun {
            lidar: lidar.clone(),
            scans,
            truth,
        })
        .collect()
}

/// Scans cast in parallel at a time by [`simulate_each`]: memory holds this many, whatever
/// the duration.
const BATCH: usize = 32;

/// Simulate `duration_s` of every lidar of `rig`, handing each scan to `sink` (lidar index,
/// scan start [s], cloud) in time order, lidar by lidar, as soon as its batch is cast (scans in
/// parallel within a batch; deterministic for a seed); returns each lidar's true trajectory.
/// Memory does not grow with the duration. A `sink` error stops the run.
pub fn simulate_each<E>(
    caster: &Caster,
    motion: &Motion,
    rig: &[RigLidar],
    body: &Body,
    duration_s: f64,
    seed: u64,
    sink: &mut dyn FnMut(usize, f64, PointCloud) -> Result<(), E>,
) -> Result<Vec<Trajectory>, E> {
    let mut truths = Vec::with_capacity(rig.len());
    for (l, lidar) in rig.iter().enumerate() {
        let period = 1.0 / lidar.model.rate_hz;
        let n = (duration_s / period).floor() as usize;
        let at = |t: f64| motion.pose(t) * lidar.robot_from_lidar_at(t);
        for start in (0..n).step_by(BATCH) {
            let batch: Vec<(f64, PointCloud)> = (start..(start + BATCH).min(n))
                .into_par_iter()
                .map(|k| {
                    let t0 = k as f64 * period;
                    (
                        t0,
                        scan_mounted(
                            caster,
                            &lidar.model,
                            t0,
                            at,
                            Some(Mount {
                                body,
                                robot_from_sensor: lidar.robot_from_lidar_at(t0),
                            }),
                            seed ^ ((l as u64) << 32) ^ k as u64,
                        ),
                    )
                })
                .collect();
            for (t0, cloud) in batch {
                sink(l, t0, cloud)?;
            }
        }
        truths.push(Trajectory {
            poses: (0..n)
                .map(|k| {
                    let t = k as f64 * period;
                    StampedPose {
                        t_s: t,
                        world_from_sensor: motion.pose(t) * lidar.robot_from_lidar_at(t),
                    }
                })
                .collect(),
        });
    }
    Ok(truths)
}
