//! Smooth rigid-body motion: position and rotation vector as sums of sinusoids (continuous
//! velocity and acceleration), sampled at a fixed rate.

use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{so3, Pose, Trajectory, Vec3};
use nalgebra::Translation3;

/// Kind of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionProfile {
    /// Full 6-DoF hand-held-like motion: rotation about every axis.
    Smooth6Dof,
    /// Ground vehicle: translation in the x-y plane, rotation about z only.
    Planar,
}

/// `(frequency [Hz], amplitude, phase [rad])` terms per axis.
const TERMS: [[(f64, f64, f64); 3]; 6] = [
    [(0.05, 3.0, 0.0), (0.13, 0.8, 1.1), (0.31, 0.2, 2.0)],
    [(0.07, 2.5, 0.4), (0.17, 0.6, 2.2), (0.29, 0.15, 0.3)],
    [(0.09, 0.6, 1.3), (0.21, 0.3, 0.7), (0.37, 0.1, 1.9)],
    [(0.11, 0.5, 0.2), (0.23, 0.3, 1.7), (0.41, 0.1, 0.9)],
    [(0.08, 0.45, 2.1), (0.19, 0.25, 0.5), (0.43, 0.1, 1.4)],
    [(0.06, 1.2, 0.9), (0.15, 0.5, 2.6), (0.33, 0.2, 0.1)],
];

fn series(axis: usize, t: f64) -> f64 {
    TERMS[axis]
        .iter()
        .map(|(f, a, p)| a * (std::f64::consts::TAU * f * t + p).sin())
        .sum()
}

/// `world_from_body` at time `t_s`.
pub fn pose_at(profile: MotionProfile, t_s: f64) -> Pose {
    let p = Vec3::new(series(0, t_s), series(1, t_s), series(2, t_s));
    let phi = Vec3::new(series(3, t_s), series(4, t_s), series(5, t_s));
    match profile {
        MotionProfile::Smooth6Dof => Pose::from_parts(Translation3::from(p), so3::exp(&phi)),
        MotionProfile::Planar => Pose::from_parts(
            Translation3::new(p.x, p.y, 0.0),
            so3::exp(&Vec3::new(0.0, 0.0, phi.z * 2.0)),
        ),
    }
}

/// `n` poses at `rate_hz` starting at `t0_s`.
pub fn smooth_trajectory(profile: MotionProfile, n: usize, rate_hz: f64, t0_s: f64) -> Trajectory {
    let poses = (0..n)
        .map(|k| {
            let t = t0_s + k as f64 / rate_hz;
            StampedPose {
                t_s: t,
                world_from_sensor: pose_at(profile, t - t0_s),
            }
        })
        .collect();
    Trajectory { poses }
}
