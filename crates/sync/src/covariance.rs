//! Consecutive motion pairs from an association, with covariances carried over from the
//! per-step covariance files.
//!
//! A motion spanning several recorded steps (or parts of steps, when interpolated) gets the
//! compounded covariance: for right perturbations, the covariance of `M_1 M_2` is
//! `Ad(M_2^-1) S_1 Ad(M_2^-1)^T + S_2`; a fraction `f` of a step contributes `f S`
//! (the step's noise spread evenly over its duration).
//!
//! That holds when the steps' errors are independent (scan-to-scan odometry). A scan-to-map
//! odometry (KISS-ICP, lidarcal's own) registers every scan to the same local map: its pose
//! errors are a jitter about the map, and a step's error is the difference of two poses'
//! jitters, so over several steps they telescope. [`StepErrors::MapAnchored`] models that:
//! the motion from pose i to pose j has the covariance `(Ad S_i Ad^T + S_j) / 2` of the
//! steps ending there (each step's covariance being twice a pose's jitter), whatever the
//! number of steps between. The map itself drifts slowly, so a pair's error also holds a
//! random walk over the steps between; its shape, the compounded covariance, is carried
//! alongside (`MotionPair::a_drift_covariance`) and its size left to the hand-eye to
//! estimate: on the simulated tunnel the rotation error of 3 s pairs was all random walk,
//! 5-19x (per axis) what the two end poses' jitter states.

use crate::associate::Association;
pub use crate::params::StepErrors;
use lidarcal_core::{se3, Mat6, MotionPair, Trajectory, Vec6};

/// A motion spanning more than this many steps (fractions counted) is map-anchored; one of
/// about a single step keeps its compounded covariance.
const SEVERAL_STEPS: f64 = 1.5;

/// Per-step covariances of one trajectory: entry `k` is the motion from pose `k-1` to `k`
/// (entry 0 unused).
#[derive(Clone, Debug, PartialEq)]
pub struct CovarianceTable {
    /// Covariance of the step ending at each pose (`None` for the first pose).
    pub steps: Vec<Option<Mat6>>,
    /// Stamps of the trajectory's poses [s].
    pub times: Vec<f64>,
    /// How the steps' errors relate.
    pub model: StepErrors,
}

impl CovarianceTable {
    /// Match stamped covariances to the poses of `traj` by end stamp within `tol_s`, their
    /// steps' errors related as `model` says. Returns the table and the number of trajectory
    /// steps with no covariance.
    pub fn from_stamped(
        traj: &Trajectory,
        rows: &[(f64, Mat6)],
        tol_s: f64,
        model: StepErrors,
    ) -> (Self, usize) {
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
                model,
            },
            missing,
        )
    }

    /// Covariance of the motion from time `t0` to `t1` of `traj` (stamps on its own clock),
    /// and, when it is map-anchored, the compounded covariance of the steps between (the
    /// drift's shape).
    fn between(&self, traj: &Trajectory, t0: f64, t1: f64) -> Option<(Mat6, Option<Mat6>)> {
        let times = &self.times;
        let mut cov = Mat6::zeros();
        let (mut first_full, mut last_full, mut count) = (Mat6::zeros(), Mat6::zeros(), 0usize);
        let mut steps_spanned = 0.0;
        let end = traj.pose_at_clamped(t1);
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
            let full = ad * step * ad.transpose();
            cov += full * frac;
            steps_spanned += frac;
            if count == 0 {
                first_full = full;
            }
            last_full = full;
            count += 1;
        }
        // A motion of about one step (a step's end times shifted by a clock offset touch a
        // sliver of the next) is that step: map anchoring is for motions over several steps.
        if self.model == StepErrors::MapAnchored && count > 1 && steps_spanned > SEVERAL_STEPS {
            return Some(((first_full + last_full) * 0.5, Some(cov)));
        }
        Some((cov, None))
    }
}

/// Consecutive motion pairs of an association. `a`/`b` and their optional covariance tables
/// give the covariances; b's stamps are on b's own clock.
pub fn motion_pairs(
    assoc: &Association,
    a: (&Trajectory, Option<&CovarianceTable>),
    b: (&Trajectory, Option<&CovarianceTable>),
) -> Vec<MotionPair> {
    motion_pairs_spanning(assoc, a, b, 0.0)
}

/// Motion pairs that span at least `min_interval_s`: one starting at every matched instant
/// and ending at the first instant that far after it (0: consecutive instants). Sliding
/// pairs use every pose; with a scan-to-map odometry their errors are those of their two end
/// poses, so that overlapping pairs still carry fresh information.
pub fn motion_pairs_spanning(
    assoc: &Association,
    a: (&Trajectory, Option<&CovarianceTable>),
    b: (&Trajectory, Option<&CovarianceTable>),
    min_interval_s: f64,
) -> Vec<MotionPair> {
    let m = &assoc.matched;
    let mut pairs = Vec::new();
    let mut j = 0;
    for i in 0..m.len() {
        j = j.max(i + 1);
        while j < m.len() && m[j].t_s - m[i].t_s < min_interval_s - 1e-9 {
            j += 1;
        }
        if j >= m.len() {
            break;
        }
        let (m0, m1) = (&m[i], &m[j]);
        let (a_cov, b_cov) = (
            a.1.and_then(|c| c.between(a.0, m0.t_s, m1.t_s)),
            b.1.and_then(|c| c.between(b.0, m0.t_b_s, m1.t_b_s)),
        );
        let b_motion = m0.world_from_b.inverse() * m1.world_from_b;
        let rate = offset_rate(b.0, &b_motion, m0.t_b_s, m1.t_b_s);
        pairs.push(MotionPair {
            t0_s: m0.t_s,
            t1_s: m1.t_s,
            a_motion: m0.world_from_a.inverse() * m1.world_from_a,
            a_covariance: a_cov.map(|c| c.0),
            b_covariance: b_cov.map(|c| c.0),
            a_drift_covariance: a_cov.and_then(|c| c.1),
            b_drift_covariance: b_cov.and_then(|c| c.1),
            b_rate: rate.map(|r| r.0),
            b_rate_noise_gain: rate.map(|r| r.1),
            b_motion,
        });
    }
    pairs
}

/// How b's motion from `t0` to `t1` (b's clock) changes with b's clock offset: shifting both
/// ends by `e` turns `B` into `Exp(-v0 e) B Exp(v1 e) = B Exp((v1 - Ad(B^-1) v0) e)`; with
/// the rate's noise gain (see [`MotionPair::b_rate_noise_gain`]).
fn offset_rate(
    b: &Trajectory,
    b_motion: &lidarcal_core::Pose,
    t0: f64,
    t1: f64,
) -> Option<(Vec6, f64)> {
    let ((v0, s0), (v1, s1)) = (b.velocity_and_span_at(t0)?, b.velocity_and_span_at(t1)?);
    Some((
        v1 - se3::adjoint(&b_motion.inverse()) * v0,
        1.0 / (s0 * s0) + 1.0 / (s1 * s1),
    ))
}
