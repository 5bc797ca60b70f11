//! Preparing a scan: range filter, downsampling, point covariances, deskewing; and the
//! instants a scan's pose refers to.

use super::{Odometry, OdometryParams, PreparedScan};
use crate::deskew::deskew_to;
use lidarcal_core::{PointCloud, Vec3};
use lidarcal_registration::covariances;
use lidarcal_registration::index::KdIndex;
use lidarcal_registration::voxel::voxel_downsample_centroid_filtered;

impl Odometry {
    /// The instant a scan's pose refers to, relative to the scan's per-point time origin: the
    /// sweep's middle when the scan is deskewed (see [`crate::deskew`]), else `None` (the
    /// stamp).
    pub(crate) fn sweep_middle_s(params: &OdometryParams, cloud: &PointCloud) -> Option<f64> {
        let t = cloud.time_s.as_ref().filter(|_| params.deskew)?;
        let (lo, hi) = t
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        (hi >= lo).then_some(0.5 * (lo + hi))
    }

    /// Whether this scan must be deskewed with the current motion (so it cannot be prepared
    /// ahead of time).
    pub(crate) fn needs_deskew(params: &OdometryParams, cloud: &PointCloud) -> bool {
        params.deskew && cloud.time_s.is_some()
    }

    /// Range filter, downsampling and point covariances of a scan that needs no deskewing:
    /// independent of the odometry state, so it can run ahead on another thread.
    pub(crate) fn prepare(params: &OdometryParams, cloud: &PointCloud) -> PreparedScan {
        Self::prepare_points(params, &cloud.points)
    }

    pub(super) fn prepare_points(params: &OdometryParams, raw: &[Vec3]) -> PreparedScan {
        let (lo, hi) = (params.min_range_m.powi(2), params.max_range_m.powi(2));
        let points = voxel_downsample_centroid_filtered(raw, params.scan_voxel_m, |p| {
            (lo..=hi).contains(&p.norm_squared())
        });
        let (covs, _) = if params.k_neighbors == 0 {
            covariances::estimate_voxel_neighbourhood(&points, params.scan_voxel_m)
        } else {
            covariances::estimate(&points, &KdIndex::new(&points), params.k_neighbors)
        };
        PreparedScan { points, covs }
    }

    /// Deskew (constant velocity, KISS-ICP sec. III-A) and prepare a scan with per-point time.
    pub(super) fn deskew_and_prepare(
        &self,
        cloud: &PointCloud,
        xi: &lidarcal_core::Vec6,
    ) -> PreparedScan {
        match (&cloud.time_s, self.last_pose.is_some()) {
            (Some(t), true) if self.params.deskew => {
                let points = deskew_to(&cloud.points, t, xi, 0.5);
                Self::prepare_points(&self.params, &points)
            }
            _ => Self::prepare(&self.params, cloud),
        }
    }

    /// The time a scan's sweep spans (first to last finite per-point time) [s], if it has times.
    pub(crate) fn sweep_span_s(cloud: &PointCloud) -> Option<f64> {
        let t = cloud.time_s.as_ref()?;
        let (lo, hi) = t
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        (hi > lo).then_some(hi - lo)
    }
}
