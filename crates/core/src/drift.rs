//! Odometry drift against a reference, in the KITTI odometry benchmark's sense: for every
//! segment of a given path length (measured on the reference), the error of the estimated
//! relative motion over that segment divided by the length.
//!
//! Both trajectories must be sampled at the same instants (pose `k` of one matches pose `k` of
//! the other); their world frames need not agree, since only relative motions are compared.

use crate::{so3, Pose};

/// Drift of an estimated trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drift {
    /// Mean translation error per unit length over all segments [%].
    pub translation_percent: f64,
    /// Mean rotation error per unit length over all segments [deg / 100 m].
    pub rotation_deg_per_100m: f64,
    /// Segments evaluated.
    pub segments: usize,
    /// Path length of the reference [m].
    pub path_length_m: f64,
    /// Translation error of the last pose relative to the first over the path length [%].
    pub end_point_percent: f64,
}

/// Drift of `estimate` against `reference` over segments of the given lengths [m] starting at
/// every `step`-th pose. Lengths longer than the path are skipped; `None` when no segment fits
/// or the inputs differ in length.
pub fn drift(
    reference: &[Pose],
    estimate: &[Pose],
    lengths_m: &[f64],
    step: usize,
) -> Option<Drift> {
    if reference.len() != estimate.len() || reference.len() < 2 {
        return None;
    }
    let mut dist = vec![0.0];
    for w in reference.windows(2) {
        let d = (w[1].translation.vector - w[0].translation.vector).norm();
        dist.push(dist[dist.len() - 1] + d);
    }
    let total = dist[dist.len() - 1];
    let (mut t_sum, mut r_sum, mut n) = (0.0, 0.0, 0usize);
    for &len in lengths_m.iter().filter(|&&l| l > 0.0 && l <= total) {
        for i in (0..reference.len()).step_by(step.max(1)) {
            let Some(j) = (i..reference.len()).find(|&j| dist[j] - dist[i] >= len) else {
                break;
            };
            let truth = reference[i].inverse() * reference[j];
            let est = estimate[i].inverse() * estimate[j];
            let err = truth.inverse() * est;
            t_sum += err.translation.vector.norm() / len;
            r_sum += so3::log(&err.rotation).norm().to_degrees() / len;
            n += 1;
        }
    }
    if n == 0 {
        return None;
    }
    let last = reference.len() - 1;
    let end = (reference[0].inverse() * reference[last]).inverse()
        * (estimate[0].inverse() * estimate[last]);
    Some(Drift {
        translation_percent: 100.0 * t_sum / n as f64,
        rotation_deg_per_100m: 100.0 * r_sum / n as f64,
        segments: n,
        path_length_m: total,
        end_point_percent: 100.0 * end.translation.vector.norm() / total.max(1e-9),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{se3, Vec6};
    use nalgebra::Translation3;

    fn straight(n: usize, scale: f64) -> Vec<Pose> {
        (0..n)
            .map(|k| {
                Pose::from_parts(
                    Translation3::new(k as f64 * scale, 0.0, 0.0),
                    Default::default(),
                )
            })
            .collect()
    }

    #[test]
    fn a_scaled_copy_drifts_by_its_scale_error() {
        let truth = straight(101, 1.0);
        let est = straight(101, 1.01);
        let d = drift(&truth, &est, &[10.0, 50.0], 1).unwrap();
        assert!((d.translation_percent - 1.0).abs() < 1e-9, "{d:?}");
        assert!((d.end_point_percent - 1.0).abs() < 1e-9);
        assert!(d.rotation_deg_per_100m.abs() < 1e-12);
        assert_eq!(d.path_length_m, 100.0);
    }

    #[test]
    fn another_world_frame_changes_nothing() {
        let truth = straight(50, 0.5);
        let g = se3::exp(&Vec6::new(3.0, -1.0, 2.0, 0.3, -0.2, 1.0));
        let est: Vec<Pose> = truth.iter().map(|p| g * p).collect();
        let d = drift(&truth, &est, &[10.0], 2).unwrap();
        assert!(d.translation_percent < 1e-9 && d.end_point_percent < 1e-9);
    }

    #[test]
    fn too_short_or_mismatched_inputs_give_none() {
        assert!(drift(&straight(5, 1.0), &straight(5, 1.0), &[10.0], 1).is_none());
        assert!(drift(&straight(5, 1.0), &straight(4, 1.0), &[1.0], 1).is_none());
    }
}
