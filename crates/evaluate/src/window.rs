//! A local window: a few seconds of every lidar's scans about one instant, placed by the
//! reference's odometry relative to its pose at that instant, so that its drift over the
//! recording does not blur what the window shows.

use lidarcal_core::{Pose, Trajectory, Vec3};

/// One deskewed scan of a lidar: its points in its own frame at the instant they were
/// deskewed to, and that instant on the reference's clock under the run's clock model.
#[derive(Clone, Debug)]
pub struct LidarScan {
    /// The instant on the reference's clock [s].
    pub reference_time_s: f64,
    /// The points, sensor frame [m].
    pub points: Vec<Vec3>,
}

/// Where a lidar sits for one evaluation: its pose in the reference's frame and how far its
/// clock offset differs from the run's (its scans then took place that much earlier on the
/// reference's clock).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// `reference_from_lidar`.
    pub reference_from_lidar: Pose,
    /// The candidate's clock offset less the run's [s].
    pub offset_shift_s: f64,
}

impl Placement {
    /// At the run's clock.
    pub fn at(reference_from_lidar: Pose) -> Self {
        Self {
            reference_from_lidar,
            offset_shift_s: 0.0,
        }
    }
}

/// Every lidar's scans in one window.
#[derive(Clone, Debug)]
pub struct Window {
    /// The window's instant on the reference's clock [s].
    pub center_s: f64,
    /// The reference's pose at `center_s` (its odometry's world frame).
    pub world_from_center: Pose,
    /// Each lidar's scans (the reference first, as the run lists them).
    pub scans: Vec<Vec<LidarScan>>,
}

impl Window {
    /// The window about `center_s`: `None` where the reference's trajectory does not cover it.
    pub fn new(reference: &Trajectory, center_s: f64, scans: Vec<Vec<LidarScan>>) -> Option<Self> {
        Some(Self {
            center_s,
            world_from_center: reference.pose_at(center_s)?,
            scans,
        })
    }

    /// `center_from_reference` at reference time `t_s` (`None` off the trajectory).
    pub fn center_from_reference(&self, reference: &Trajectory, t_s: f64) -> Option<Pose> {
        Some(self.world_from_center.inverse() * reference.pose_at(t_s)?)
    }

    /// Lidar `k`'s points placed by `placement`, in the window's frame, each scan with its
    /// sensor's origin; scans the trajectory does not cover are left out.
    pub fn placed(
        &self,
        reference: &Trajectory,
        k: usize,
        placement: &Placement,
    ) -> Vec<(Vec3, Vec<Vec3>)> {
        self.place(reference, &self.scans[k], placement)
    }

    /// `scans` (a lidar's, thinned, say) placed as [`Self::placed`] places them.
    pub fn place(
        &self,
        reference: &Trajectory,
        scans: &[LidarScan],
        placement: &Placement,
    ) -> Vec<(Vec3, Vec<Vec3>)> {
        scans
            .iter()
            .filter_map(|s| {
                let c = self.center_from_reference(
                    reference,
                    s.reference_time_s - placement.offset_shift_s,
                )? * placement.reference_from_lidar;
                Some((
                    c.translation.vector,
                    s.points
                        .iter()
                        .map(|p| c * nalgebra::Point3::from(*p))
                        .map(|p| p.coords)
                        .collect(),
                ))
            })
            .collect()
    }
}
