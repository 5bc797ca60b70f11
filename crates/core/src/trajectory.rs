//! Time-stamped trajectories: `world_from_sensor` poses sorted by time.

use crate::{se3, Pose, Vec6};

/// Largest magnitude a stamp [s] or a coordinate [m] may have: a stamp of 1e12 s is 31,000
/// years, a coordinate of 1e12 m beyond the solar system. A larger number is a unit or parse
/// mistake (nanoseconds read as seconds), and would swamp every sum it entered: the readers
/// skip or refuse it.
pub const MAX_MAGNITUDE: f64 = 1e12;

/// `v` is finite and within [`MAX_MAGNITUDE`].
pub fn is_plausible(v: f64) -> bool {
    v.abs() <= MAX_MAGNITUDE
}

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
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SortReport {
    /// True when the input was not in time order.
    pub was_unsorted: bool,
    /// Poses dropped because their stamp repeated an earlier one (the first is kept).
    pub duplicates_dropped: usize,
    /// Places where a stamp is earlier than the one before it, in the input's order ...
    pub steps_back: usize,
    /// ... the largest such step [s] ...
    pub largest_step_back_s: f64,
    /// ... and the stamp it went back from [s].
    pub largest_step_back_at_s: f64,
}

impl SortReport {
    /// How the input's stamps went back, for a warning (`None` when in order).
    pub fn out_of_order(&self) -> Option<String> {
        if !self.was_unsorted {
            return None;
        }
        let times = if self.steps_back == 1 {
            "once"
        } else {
            "times"
        };
        let count = if self.steps_back == 1 {
            String::new()
        } else {
            format!("{} ", self.steps_back)
        };
        // One large step back in an otherwise ordered file is a clock set back while
        // recording; sorting then interleaves the poses on either side of it.
        let why = if self.steps_back <= 3 {
            ": a clock set back while recording (NTP, PTP) interleaves the poses around it when sorted, and the motion there is wrong; record on a clock that is not stepped, or cut the file there"
        } else {
            ""
        };
        Some(format!(
            "stamps were not in time order; sorted (they go back {count}{times}, by up to {:.3} s, from {:.3} s){why}",
            self.largest_step_back_s, self.largest_step_back_at_s
        ))
    }
}

impl Trajectory {
    /// Sort by time (stable) and drop repeated stamps, reporting what was done.
    pub fn from_unsorted(mut poses: Vec<StampedPose>) -> (Self, SortReport) {
        let (mut steps_back, mut largest, mut largest_at) = (0, 0.0f64, 0.0);
        for w in poses.windows(2) {
            let back = w[0].t_s - w[1].t_s;
            if back > 0.0 {
                steps_back += 1;
                if back > largest {
                    (largest, largest_at) = (back, w[0].t_s);
                }
            }
        }
        poses.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let before = poses.len();
        poses.dedup_by(|later, earlier| later.t_s == earlier.t_s);
        let report = SortReport {
            was_unsorted: steps_back > 0,
            duplicates_dropped: before - poses.len(),
            steps_back,
            largest_step_back_s: largest,
            largest_step_back_at_s: largest_at,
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

    /// The median time between consecutive poses [s] (its sample period), `None` with fewer
    /// than two poses.
    pub fn median_step_s(&self) -> Option<f64> {
        let mut d: Vec<f64> = self.poses.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
        if d.is_empty() {
            return None;
        }
        let mid = d.len() / 2;
        Some(*d.select_nth_unstable_by(mid, f64::total_cmp).1)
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

    /// Body velocity at `t` (as [`Trajectory::velocity_at`]) by the difference of the poses
    /// `half_span_s` either side (cut to the trajectory's span): an odometry's error from
    /// one pose to the next, which the difference of neighbours turns into a velocity error
    /// ten times its size at 10 Hz, is averaged over the span. `None` outside the trajectory.
    pub fn velocity_over(&self, t: f64, half_span_s: f64) -> Option<Vec6> {
        let n = self.poses.len();
        if n < 2 || self.bracket(t).is_none() {
            return None;
        }
        let (first, last) = (self.poses[0].t_s, self.poses[n - 1].t_s);
        let (t0, t1) = ((t - half_span_s).max(first), (t + half_span_s).min(last));
        if !(t1 > t0) {
            return None;
        }
        let (p0, p1) = (self.pose_at(t0)?, self.pose_at(t1)?);
        Some(se3::log(&(p0.inverse() * p1)) / (t1 - t0))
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

    /// A clock set back 0.25 s at 2.0 s of a 10 Hz file: one step back, named with its size
    /// and place; a file in order says nothing.
    #[test]
    fn a_clock_set_back_is_named_by_its_step() {
        let pose = |t: f64| StampedPose {
            t_s: t,
            world_from_sensor: Pose::identity(),
        };
        let stamps: Vec<f64> = (0..40)
            .map(|k| k as f64 * 0.1 - if k > 20 { 0.25 } else { 0.0 })
            .collect();
        let (t, r) = Trajectory::from_unsorted(stamps.iter().map(|&t| pose(t)).collect());
        assert!(t.poses.windows(2).all(|w| w[0].t_s < w[1].t_s));
        assert_eq!(r.steps_back, 1);
        assert!((r.largest_step_back_s - 0.15).abs() < 1e-9, "{r:?}");
        assert!((r.largest_step_back_at_s - 2.0).abs() < 1e-9);
        let text = r.out_of_order().unwrap();
        assert!(
            text.contains("go back once, by up to 0.150 s, from 2.000 s"),
            "{text}"
        );
        assert!(text.contains("clock set back"), "{text}");
        let (_, r) = Trajectory::from_unsorted(vec![pose(0.0), pose(0.1)]);
        assert_eq!(r.out_of_order(), None);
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

    /// A steady motion with its poses knocked up and down by 5-10 mm (an odometry's error
    /// from one pose to the next): the neighbours' difference makes a vertical velocity of
    /// 75 mm/s of it, the difference over a second a fifth of that.
    #[test]
    fn a_velocity_over_a_span_averages_the_poses_errors() {
        let poses = (0..=40)
            .map(|i| {
                let t = 0.1 * i as f64;
                let knock = if i % 3 == 0 { 0.01 } else { -0.005 };
                StampedPose {
                    t_s: t,
                    world_from_sensor: se3::exp(&Vec6::new(t, 0.0, knock, 0.0, 0.0, 0.0)),
                }
            })
            .collect();
        let tr = Trajectory { poses };
        let near = tr.velocity_at(2.0).unwrap();
        let over = tr.velocity_over(2.0, 0.5).unwrap();
        assert!(near[2].abs() > 0.07, "{near}");
        assert!(over[2].abs() < 0.016, "{over}");
        assert!((over[0] - 1.0).abs() < 1e-9, "{over}");
        // Cut to the span at its ends, refused outside it.
        assert!((tr.velocity_over(0.0, 0.5).unwrap()[0] - 1.0).abs() < 1e-9);
        assert!(tr.velocity_over(4.5, 0.5).is_none());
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
