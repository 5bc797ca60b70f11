//! The reference's own drift under a keyframe's map.
//!
//! A keyframe registers the other lidar's scan into a local map of the reference's scans,
//! each placed by the reference's odometry relative to its pose at the keyframe's instant
//! `t_a`. The odometry's error between `t_a` and those scans moves the map, and the match
//! with it, by more than the match's own covariance says: in a hall, where the reference's
//! odometry holds its height loosely, its stated 3 s drift in height is 30-80 mm, and a
//! lidar whose height only the keyframes give saw its windows' height wander by 20 mm where
//! that drift was largest. Over seconds these errors come and go with how well the
//! reference's odometry is pinned, which a scale common to every keyframe cannot follow.
//!
//! The odometry's steps are taken as independent (its covariance file: each motion's 6x6
//! covariance, right perturbation). Map scan `j` is displaced, in the reference's frame at
//! `t_a`, by `delta_j = sum_i Ad(Q_i) e_i` over the steps `i` between `t_a` and `t_j`
//! (`Q_i` the step's end relative to the pose at `t_a`, `e_i` its error). The match lands on
//! about the mean displacement of the map's `n` scans, whose covariance is
//! `sum_i (n_i / n)^2 Ad(Q_i) C_i Ad(Q_i)'`, `n_i` the scans whose path crosses step `i`;
//! moving the map by `delta` (left, in the reference's frame) moves the measured `a_from_b`
//! by `Ad(b_from_a) delta` (right).

use lidarcal_core::{se3, Mat6, Pose, Trajectory};
use lidarcal_io::covariance::StampedCovariance;

/// The reference's odometry as the drift needs it: its trajectory and each motion's
/// covariance, stamped with the pose that ends it (sorted by time).
#[derive(Clone, Copy)]
pub(crate) struct ReferenceDrift<'a> {
    pub(crate) trajectory: &'a Trajectory,
    pub(crate) steps: &'a [StampedCovariance],
}

impl ReferenceDrift<'_> {
    /// The covariance the reference's drift adds to a keyframe at `t_a` measuring `a_from_b`
    /// on a map of the reference's scans at `map_times` (right perturbation of `a_from_b`);
    /// zero without map times or where the trajectory does not cover `t_a`.
    pub(crate) fn of_keyframe(&self, t_a: f64, map_times: &[f64], a_from_b: &Pose) -> Mat6 {
        let n = map_times.len();
        let Some(world_from_a) = self.trajectory.pose_at(t_a).filter(|_| n > 0) else {
            return Mat6::zeros();
        };
        let (lo, hi) = map_times
            .iter()
            .fold((t_a, t_a), |(lo, hi), &t| (lo.min(t), hi.max(t)));
        let first = self.steps.partition_point(|s| s.t_s <= lo);
        let a_from_world = world_from_a.inverse();
        let mut sum = Mat6::zeros();
        for step in self.steps[first..].iter().take_while(|s| s.t_s <= hi) {
            // The step ends at `e`; it lies on scan j's path from t_a when t_a < e <= t_j
            // (after) or t_j < e <= t_a (before).
            let e = step.t_s;
            let crossing = map_times
                .iter()
                .filter(|&&t| if e > t_a { t >= e } else { t < e })
                .count();
            if crossing == 0 {
                continue;
            }
            let Some(world_from_e) = self.trajectory.pose_at(e) else {
                continue;
            };
            let ad = se3::adjoint(&(a_from_world * world_from_e));
            let w = crossing as f64 / n as f64;
            sum += ad * step.covariance * ad.transpose() * (w * w);
        }
        let to_b = se3::adjoint(&a_from_b.inverse());
        let out = to_b * sum * to_b.transpose();
        (out + out.transpose()) * 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{StampedPose, Vec6};

    /// A straight trajectory at 10 Hz, each step's height uncertain by 1 mm.
    fn straight() -> (Trajectory, Vec<StampedCovariance>) {
        let poses = (0..=100)
            .map(|i| StampedPose {
                t_s: 0.1 * i as f64,
                world_from_sensor: se3::exp(&Vec6::new(0.1 * i as f64, 0.0, 0.0, 0.0, 0.0, 0.0)),
            })
            .collect();
        let mut c = Mat6::zeros();
        c[(2, 2)] = 1e-6;
        let steps = (1..=100)
            .map(|i| StampedCovariance {
                t_s: 0.1 * i as f64,
                covariance: c,
            })
            .collect();
        (Trajectory { poses }, steps)
    }

    /// A map of the scans at the keyframe's own instant has no drift; one of scans k steps
    /// away on one side has k steps' variance; on both sides, each side's steps count at half
    /// weight, a quarter of the variance each; the lidar's own axes carry it (a lidar turned
    /// 90 degrees about x sees the height along its y).
    #[test]
    fn the_map_drifts_by_the_steps_between_its_scans_and_the_keyframe() {
        let (trajectory, steps) = straight();
        let drift = ReferenceDrift {
            trajectory: &trajectory,
            steps: &steps,
        };
        let id = Pose::identity();
        assert!(drift.of_keyframe(5.05, &[5.05], &id).norm() < 1e-15);
        let one_side = drift.of_keyframe(5.05, &[5.45], &id);
        assert!(
            (one_side[(2, 2)] - 4e-6).abs() < 1e-12,
            "{}",
            one_side[(2, 2)]
        );
        let both = drift.of_keyframe(5.05, &[4.65, 5.45], &id);
        assert!((both[(2, 2)] - 2e-6).abs() < 1e-12, "{}", both[(2, 2)]);
        // Two scans on one side share the nearer steps: (4 * 1 + 4 * 1/4) steps.
        let shared = drift.of_keyframe(5.05, &[5.45, 5.85], &id);
        assert!((shared[(2, 2)] - 5e-6).abs() < 1e-12, "{}", shared[(2, 2)]);
        let turned = se3::exp(&Vec6::new(
            0.0,
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
        ));
        let seen = drift.of_keyframe(5.05, &[5.45], &turned);
        assert!((seen[(1, 1)] - 4e-6).abs() < 1e-12 && seen[(2, 2)].abs() < 1e-12);
        // Outside the trajectory: nothing known, nothing added.
        assert_eq!(drift.of_keyframe(50.0, &[50.4], &id), Mat6::zeros());
    }
}
