//! Consecutive motion pairs from an association, with covariances carried over from the
//! per-step covariance files.
//!
//! A motion spanning several recorded steps (or parts of steps, when interpolated) gets the
//! compounded covariance: for right perturbations, the covariance of `M_1 M_2` is
//! `Ad(M_2^-1) S_1 Ad(M_2^-1)^T + S_2`; a fraction `f` of a step contributes `f S`
//! (the step's noise spread evenly over its duration).

use crate::associate::Association;
use lidarcal_core::{se3, Mat6, MotionPair, Pose, Trajectory};

/// Per-step covariances of one trajectory: entry `k` is the motion from pose `k-1` to `k`
/// (entry 0 unused).
#[derive(Clone, Debug, PartialEq)]
pub struct CovarianceTable {
    /// Covariance of the step ending at each pose (`None` for the first pose).
    pub steps: Vec<Option<Mat6>>,
    /// Stamps of the trajectory's poses [s].
    pub times: Vec<f64>,
}

impl CovarianceTable {
    /// Match stamped covariances to the poses of `traj` by end stamp within `tol_s`.
    /// Returns the table and the number of trajectory steps with no covariance.
    pub fn from_stamped(traj: &Trajectory, rows: &[(f64, Mat6)], tol_s: f64) -> (Self, usize) {
        let mut steps = vec![None; traj.len()];
        let mut missing = 0;
        for (k, p) in traj.poses.iter().enumerate().skip(1) {
            let j = rows.partition_point(|r| r.0 < p.t_s - tol_s);
            match rows.get(j) {
                Some(r) if (r.0 - p.t_s).abs() <= tol_s => steps[k] = Some(r.1),
                _ => missing += 1,
            }
        }
        (
            Self {
                steps,
                times: traj.poses.iter().map(|p| p.t_s).collect(),
            },
            missing,
        )
    }

    /// Covariance of the motion from time `t0` to `t1` of `traj` (stamps on its own clock).
    fn between(&self, traj: &Trajectory, t0: f64, t1: f64) -> Option<Mat6> {
        let times = &self.times;
        let mut cov = Mat6::zeros();
        let end = pose_at(traj, t1);
        let first = times.partition_point(|&t| t <= t0).max(1);
        for k in first..times.len() {
            let (s0, s1) = (times[k - 1], times[k]);
            if s0 >= t1 {
                break;
            }
            let overlap = (s1.min(t1) - s0.max(t0)).max(0.0);
            let frac = if s1 > s0 { overlap / (s1 - s0) } else { 0.0 };
            if frac <= 0.0 {
                continue;
            }
            let step = self.steps.get(k).copied().flatten()?;
            // Transport to the end frame of the whole motion.
            let after = traj.poses[k].world_from_sensor.inverse() * end;
            let ad = se3::adjoint(&after.inverse());
            cov += ad * step * ad.transpose() * frac;
        }
        Some(cov)
    }
}

fn pose_at(traj: &Trajectory, t: f64) -> Pose {
    let k = traj.poses.partition_point(|p| p.t_s < t);
    if k == 0 {
        return traj.poses[0].world_from_sensor;
    }
    if k >= traj.len() {
        return traj.poses[traj.len() - 1].world_from_sensor;
    }
    let (p0, p1) = (&traj.poses[k - 1], &traj.poses[k]);
    let s = if p1.t_s > p0.t_s {
        (t - p0.t_s) / (p1.t_s - p0.t_s)
    } else {
        0.0
    };
    se3::interpolate(&p0.world_from_sensor, &p1.world_from_sensor, s)
}

/// Consecutive motion pairs of an association. `a`/`b` and their optional covariance tables
/// give the covariances; b's stamps are on b's own clock.
pub fn motion_pairs(
    assoc: &Association,
    a: (&Trajectory, Option<&CovarianceTable>),
    b: (&Trajectory, Option<&CovarianceTable>),
) -> Vec<MotionPair> {
    assoc
        .matched
        .windows(2)
        .map(|w| {
            let (m0, m1) = (&w[0], &w[1]);
            MotionPair {
                t0_s: m0.t_s,
                t1_s: m1.t_s,
                a_motion: m0.world_from_a.inverse() * m1.world_from_a,
                b_motion: m0.world_from_b.inverse() * m1.world_from_b,
                a_covariance: a.1.and_then(|c| c.between(a.0, m0.t_s, m1.t_s)),
                b_covariance: b.1.and_then(|c| c.between(b.0, m0.t_b_s, m1.t_b_s)),
            }
        })
        .collect()
}
