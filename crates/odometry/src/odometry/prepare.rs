//! Preparing a scan: range filter, downsampling, point covariances, deskewing.

use super::startup::startup_voxel_m;
use super::{Odometry, OdometryParams, PreparedScan, TimedScan};
use crate::deskew::deskew_over;
use lidarcal_core::{Mat3, PointCloud, Vec3, Vec6};
use lidarcal_registration::covariances;
use lidarcal_registration::index::KdIndex;
use lidarcal_registration::voxel::{voxel_downsample_centroid_filtered, voxel_downsample_timed};

impl Odometry {
    /// Range filter, downsampling and point covariances of a scan that needs no deskewing:
    /// independent of the odometry state, so it can run ahead on another thread.
    pub fn prepare(params: &OdometryParams, cloud: &PointCloud) -> PreparedScan {
        Self::prepare_points(params, &cloud.points)
    }

    /// A scan's points range-filtered and thinned as [`Self::prepare`] does, without the
    /// covariances (a scan only placed, not registered).
    pub fn thinned(params: &OdometryParams, raw: &[Vec3]) -> Vec<Vec3> {
        voxel_downsample_centroid_filtered(raw, params.scan_voxel_m, in_range(params))
    }

    /// A timed sweep's points deskewed to its middle with the sweep's motion `xi`, as
    /// [`Self::deskew_timed`] does, without the covariances.
    pub fn deskewed_points(scan: &TimedScan, xi: &Vec6) -> Vec<Vec3> {
        let c = &scan.centroids;
        deskew_over(
            &c.points,
            &c.times_s,
            scan.sweep.unwrap_or((0.0, 0.0)),
            xi,
            0.5,
        )
    }

    pub(super) fn prepare_points(params: &OdometryParams, raw: &[Vec3]) -> PreparedScan {
        let points = Self::thinned(params, raw);
        let covs = Self::point_covariances(params, &points);
        PreparedScan {
            points,
            covs,
            fine: Vec::new(),
        }
    }

    fn point_covariances(params: &OdometryParams, points: &[Vec3]) -> Vec<Mat3> {
        if params.covariance_cell_m > 0.0 {
            covariances::estimate_cell_moments(points, params.covariance_cell_m).0
        } else if params.k_neighbors == 0 {
            covariances::estimate_voxel_neighbourhood(points, params.scan_voxel_m).0
        } else {
            covariances::estimate(points, &KdIndex::new(points), params.k_neighbors).0
        }
    }

    /// Range filter and downsampling of a sweep with per-point times, before deskewing (see
    /// [`TimedScan`]): independent of the odometry state, so it can run ahead on another
    /// thread. `None` when the scan has no per-point times or deskewing is off.
    pub fn timed(params: &OdometryParams, cloud: &PointCloud) -> Option<TimedScan> {
        let times = cloud.time_s.as_ref().filter(|_| params.deskew)?;
        let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
        for &v in times.iter().filter(|v| v.is_finite()) {
            if v < t0 {
                t0 = v;
            }
            if v > t1 {
                t1 = v;
            }
        }
        let sweep = (t1 >= t0).then_some((t0, t1 - t0));
        let (t0, span) = sweep.unwrap_or((0.0, 0.0));
        let (lo, hi) = (params.min_range_m.powi(2), params.max_range_m.powi(2));
        let centroids =
            voxel_downsample_timed(&cloud.points, times, params.scan_voxel_m, (t0, span), |p| {
                (lo..=hi).contains(&p.norm_squared())
            });
        Some(TimedScan {
            centroids,
            sweep,
            covs: None,
            fine: None,
        })
    }

    /// A timed sweep deskewed to its middle with the sweep's motion `xi` (`Log` of start to
    /// end, right perturbation), with its point covariances: those of its first deskewing when
    /// `keep` (and kept for the next), since a better motion moves the points by millimetres
    /// and their neighbourhoods' shape far less.
    pub fn deskew_timed(
        params: &OdometryParams,
        scan: &mut TimedScan,
        xi: &Vec6,
        keep: bool,
    ) -> PreparedScan {
        let c = &scan.centroids;
        let sweep = scan.sweep.unwrap_or((0.0, 0.0));
        let points = deskew_over(&c.points, &c.times_s, sweep, xi, 0.5);
        let fine = scan.fine.as_ref().map_or_else(Vec::new, |f| {
            deskew_over(&f.points, &f.times_s, sweep, xi, 0.5)
        });
        let covs = match (&scan.covs, keep) {
            (Some(covs), _) => covs.clone(),
            (None, true) => scan
                .covs
                .insert(Self::point_covariances(params, &points))
                .clone(),
            (None, false) => Self::point_covariances(params, &points),
        };
        PreparedScan { points, covs, fine }
    }
}

fn in_range(params: &OdometryParams) -> impl Fn(&Vec3) -> bool {
    let (lo, hi) = (params.min_range_m.powi(2), params.max_range_m.powi(2));
    move |p: &Vec3| (lo..=hi).contains(&p.norm_squared())
}

impl PreparedScan {
    /// Add the scan's points at the start-up's fine resolution (see [`PreparedScan::fine`]).
    pub fn add_startup_points(&mut self, params: &OdometryParams, cloud: &PointCloud) {
        self.fine = voxel_downsample_centroid_filtered(
            &cloud.points,
            startup_voxel_m(params),
            in_range(params),
        );
    }
}

impl TimedScan {
    /// Add the sweep's points at the start-up's fine resolution, deskewed with the rest
    /// (see [`PreparedScan::fine`]).
    pub fn add_startup_points(&mut self, params: &OdometryParams, cloud: &PointCloud) {
        let (Some(times), Some(sweep)) = (cloud.time_s.as_ref(), self.sweep) else {
            return;
        };
        self.fine = Some(voxel_downsample_timed(
            &cloud.points,
            times,
            startup_voxel_m(params),
            sweep,
            in_range(params),
        ));
    }
}
