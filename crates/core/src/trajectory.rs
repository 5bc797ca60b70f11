//! Time-stamped trajectories: `world_from_sensor` poses sorted by time.

use crate::{se3, Pose, Vec6};

/// One pose of a trajectory: `world_from_sensor` at `t_s` [s].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose {
    /// Time stamp [s] on the sensor's clock.
    pub t_s: f64,
    /// `world_from_sensor`.
    pub world_from_sensor: Pose,
}

/// A trajectory, strictly increasing in time once built by [`Trajectory::from_unsorted`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// Poses, sorted by time.
    pub poses: Vec<StampedPose>,
}

/// What [`Trajectory::from_unsorted`] had to fix.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SortReport {
    /// True when the input was not in time order.
    pub was_unsorted: bool,
    /// Poses dropped because their stamp repeated an earlier one (the first is kept).
    pub duplicates_dropped: usize,
}

impl Trajectory {
    /// Sort by time (stable) and drop repeated stamps, reporting what was done.
    pub fn from_unsorted(mut poses: Vec<StampedPose>) -> (Self, SortReport) {
        let was_unsorted = poses.windows(2).any(|w| w[1].t_s < w[0].t_s);
        poses.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let before = poses.len();
        poses.dedup_by(|later, earlier| later.t_s == earlier.t_s);
        let report = SortReport {
            was_unsorted,
            duplicates_dropped: before - poses.len(),
        };
        (Self { poses }, report)
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// True when there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Time span `(first, last)` [s], `None` when empty.
    pub fn span_s(&self) -> Option<(f64, f64)> {
        Some((self.poses.first()?.t_s, self.poses.last()?.t_s))
    }

    /// Where `t` falls: `(i, j, s)` with `t` between the stamps of poses `i` and `j = i + 1`
    /// at fraction `s` in [0, 1) (`i == j`, `s = 0` when `t` is a stamp). `None` before the
    /// first stamp or after the last.
    pub fn bracket(&self, t: f64) -> Option<(usize, usize, f64)> {
        let k = self.poses.partition_point(|p| p.t_s < t); // first pose at or after t
        let at = self.poses.get(k)?;
        if at.t_s == t {
            return Some((k, k, 0.0));
        }
        if k == 0 {
            return None;
        }
        let (t0, t1) = (self.poses[k - 1].t_s, at.t_s);
        Some((k - 1, k, (t - t0) / (t1 - t0)))
    }

    /// The pose at `t`: the pose stamped `t`, or the SE(3) interpolation (constant body
    /// velocity, [`se3::interpolate`]) of the two around it; `None` outside the trajectory's
    /// span. The one pose-at-time of the workspace.
    pub fn pose_at(&self, t: f64) -> Option<Pose> {
        let (i, j, s) = self.bracket(t)?;
        let (a, b) = (
            &self.poses[i].world_from_sensor,
            &self.poses[j].world_from_sensor,
        );
        Some(if i == j {
            *a
        } else {
            se3::interpolate(a, b, s)
        })
    }

    /// Body velocity at `t` (a right-perturbation rate: `pose(t + e) = pose(t) Exp(v e)` to
    /// first order) [m/s, rad/s], by central difference over one sample spacing either side
    /// (a one-sided difference at the ends); `None` outside the span or with fewer than two
    /// poses.
    pub fn velocity_at(&self, t: f64) -> Option<Vec6> {
        self.velocity_and_span_at(t).map(|v| v.0)
    }

    /// [`Trajectory::velocity_at`] and the span of the difference it was taken over [s].
    pub fn velocity_and_span_at(&self, t: f64) -> Option<(Vec6, f64)> {
        let (i, j, _) = self.bracket(t)?;
        let n = self.poses.len();
        if n < 2 {
            return None;
        }
        let h = if i == j {
            let lo = self.poses[i.saturating_sub(1)].t_s;
            let hi = self.poses[(i + 1).min(n - 1)].t_s;
            0.5 * (hi - lo)
        } else {
            self.poses[j].t_s - self.poses[i].t_s
        };
        let (first, last) = (self.poses[0].t_s, self.poses[n - 1].t_s);
        let (t0, t1) = ((t - h).max(first), (t + h).min(last));
        if !(t1 > t0) {
            return None;
        }
        let (p0, p1) = (self.pose_at(t0)?, self.pose_at(t1)?);
        Some((se3::log(&(p0.inverse() * p1)) / (t1 - t0), t1 - t0))
    }

    /// [`Trajectory::pose_at`], held at the first or last pose outside the span.
    ///
    /// # Panics
    /// On an empty trajectory.
    pub fn pose_at_clamped(&self, t: f64) -> Pose {
        let (first, last) = (&self.poses[0], &self.poses[self.poses.len() - 1]);
        if t <= first.t_s {
            first.world_from_sensor
        } else if t >= last.t_s {
            last.world_from_sensor
        } else {
            self.pose_at(t).unwrap_or(last.world_from_sensor)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj() -> Trajectory {
        let poses = [0.0, 1.0, 3.0]
            .iter()
            .map(|&t| StampedPose {
                t_s: t,
                world_from_sensor: se3::exp(&Vec6::new(t, 0.0, 0.0, 0.0, 0.0, 0.1 * t)),
            })
            .collect();
        Trajectory { poses }
    }

    #[test]
    fn velocity_is_the_constant_rate_between_samples() {
        let tr = traj();
        // Constant body velocity (1, 0, 0, 0, 0, 0.1) per second throughout.
        for t in [0.0, 0.5, 1.0, 2.2, 3.0] {
            let v = tr.velocity_at(t).unwrap();
            assert!(
                (v - Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.1)).norm() < 1e-12,
                "{t}: {v}"
            );
        }
        assert!(tr.velocity_at(3.5).is_none());
    }

    #[test]
    fn pose_at_interpolates_inside_and_refuses_outside() {
        let tr = traj();
        assert_eq!(tr.bracket(2.0), Some((1, 2, 0.5)));
        assert_eq!(tr.bracket(1.0), Some((1, 1, 0.0)));
        assert_eq!(tr.pose_at(3.0), Some(tr.poses[2].world_from_sensor));
        assert!(tr.pose_at(-0.1).is_none() && tr.pose_at(3.1).is_none());
        // Constant velocity between 1 and 3: the middle is Exp(2 * xi).
        let mid = tr.pose_at(2.0).unwrap();
        let expected = se3::exp(&Vec6::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.2));
        assert!(se3::log(&(expected.inverse() * mid)).norm() < 1e-12);
        assert_eq!(tr.pose_at_clamped(9.0), tr.poses[2].world_from_sensor);
        assert_eq!(tr.pose_at_clamped(-9.0), tr.poses[0].world_from_sensor);
    }
}
