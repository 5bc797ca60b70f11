//! Body velocities along a finished trajectory, for a second deskewing pass.
//!
//! Online, a sweep can only be deskewed with the velocity of the sweeps before it (KISS-ICP's
//! constant-velocity model) or of its own first registration; both carry one motion's full
//! error, which distorts the sweep by up to half of it at its ends and, through the distorted
//! sweep, biases the next pose. Offline, the whole first-pass trajectory is known, so the
//! velocity at a sweep can be fitted to the poses on both sides of it: a straight line in the
//! tangent space at that pose through `2 * half_window + 1` poses. On a symmetric window the
//! slope is free of the path's curvature (its cubic term biases it: 6% on a 4 rad/s bob over
//! five poses at 10 Hz) and its noise is about `sigma / sqrt(sum dt^2)`, a quarter of a
//! one-step difference's.

use lidarcal_core::{se3, Pose, Vec6};

/// Body velocity (right perturbation per second, x y z rx ry rz) at each pose of a trajectory
/// stamped `times_s` (increasing): the least-squares slope of `Log(pose_k^-1 pose_j)` over
/// `j` within `half_window` of `k`. `None` where fewer than two poses with distinct times fall
/// in the window.
pub fn body_velocities(times_s: &[f64], poses: &[Pose], half_window: usize) -> Vec<Option<Vec6>> {
    let n = times_s.len().min(poses.len());
    (0..n)
        .map(|k| body_velocity(times_s, poses, k, half_window))
        .collect()
}

/// The velocity of [`body_velocities`] at pose `k` alone: it needs the poses up to
/// `k + half_window` (fewer at the end of the sequence), so a second pass can follow the first
/// a few poses behind.
pub fn body_velocity(
    times_s: &[f64],
    poses: &[Pose],
    k: usize,
    half_window: usize,
) -> Option<Vec6> {
    let n = times_s.len().min(poses.len());
    let lo = k.saturating_sub(half_window);
    let hi = (k + half_window + 1).min(n);
    let inv = poses[k].inverse();
    let samples: Vec<(f64, Vec6)> = (lo..hi)
        .map(|j| (times_s[j] - times_s[k], se3::log(&(inv * poses[j]))))
        .collect();
    let m = samples.len() as f64;
    let mean_t = samples.iter().map(|s| s.0).sum::<f64>() / m;
    let mean_x = samples.iter().map(|s| s.1).sum::<Vec6>() / m;
    let stt: f64 = samples.iter().map(|s| (s.0 - mean_t).powi(2)).sum();
    if !(stt > 1e-12) {
        return None;
    }
    let stx: Vec6 = samples
        .iter()
        .map(|s| (s.1 - mean_x) * (s.0 - mean_t))
        .sum();
    Some(stx / stt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_is_recovered_exactly_and_a_curved_path_closely() {
        let v = Vec6::new(1.0, -0.2, 0.1, 0.05, -0.1, 0.3);
        let times: Vec<f64> = (0..20).map(|k| k as f64 * 0.1).collect();
        let poses: Vec<Pose> = times.iter().map(|t| se3::exp(&(v * *t))).collect();
        for (k, est) in body_velocities(&times, &poses, 2).into_iter().enumerate() {
            let err = (est.expect("enough poses") - v).norm();
            assert!(err < 1e-9, "pose {k}: {err}");
        }
        // A bobbing motion: vertical position 0.03 sin(4 t) while moving forward at 1 m/s (a
        // legged robot's step). A line through 5 poses at 10 Hz (+-0.2 s) underestimates a
        // sinusoid's slope by 3 (sin u - u cos u) / u^3 = 0.94 at u = 0.8, so the fitted
        // vertical velocity is within 10% of the true 0.12 cos(4 t): 1 mm over a sweep.
        let poses: Vec<Pose> = times
            .iter()
            .map(|t| se3::exp(&Vec6::new(*t, 0.0, 0.03 * (4.0 * t).sin(), 0.0, 0.0, 0.0)))
            .collect();
        let est = body_velocities(&times, &poses, 2);
        for k in 2..18 {
            let truth = 0.12 * (4.0 * times[k]).cos();
            let e = est[k].expect("enough poses");
            assert!(
                (e[2] - truth).abs() < 0.1 * 0.12,
                "pose {k}: {} vs {truth}",
                e[2]
            );
            assert!((e[0] - 1.0).abs() < 1e-3);
        }
        // One pose: no velocity.
        assert!(body_velocities(&times[..1], &poses[..1], 2)[0].is_none());
    }
}
