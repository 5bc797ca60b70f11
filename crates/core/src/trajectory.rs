//! Time-stamped trajectories: `world_from_sensor` poses sorted by time.

use crate::Pose;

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
}
