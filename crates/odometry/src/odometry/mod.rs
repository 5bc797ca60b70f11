//! The odometry loop (KISS-ICP's `RegisterFrame`, with VGICP correspondences), in three
//! parts along its seams:
//!
//! * [`prepare`]: range filter, downsampling, point covariances and deskewing of a scan;
//! * [`matching`]: the scan-to-map match from the constant-velocity prediction, coarse to fine
//!   when it is poor, with rival matches;
//! * [`admission`]: the motion's covariance and whether the scan enters the map.
//!
//! This file holds the state and the per-scan entry points that run them in order.

mod admission;
mod matching;
mod prepare;
mod startup;
mod weak;

use crate::adaptive_threshold::AdaptiveThreshold;
use crate::gaussian_map::GaussianMap;
pub use crate::params::OdometryParams;
use lidarcal_core::{se3, Mat6, PointCloud, Pose, Vec3, Vec6};

/// What one scan gave.
#[derive(Clone, Debug)]
pub struct FrameResult {
    /// `world_from_sensor` at this scan (the first scan is the world).
    pub world_from_sensor: Pose,
    /// `previous_from_current`.
    pub motion: Pose,
    /// Covariance of `motion` (x y z rx ry rz, right perturbation); zero for the first scan.
    pub covariance: Mat6,
    /// Scan points used after downsampling.
    pub points: usize,
    /// Correspondences with the map.
    pub correspondences: usize,
    /// Registration converged.
    pub converged: bool,
    /// Fine registration iterations.
    pub iterations: usize,
    /// The scan was added to the map (false when its match was doubtful, see
    /// [`OdometryParams::doubtful_match_deg`]).
    pub in_map: bool,
    /// Directions of the match weaker than the motion prediction, held to it (see
    /// [`OdometryParams::prediction_sigma_m`]).
    pub held_directions: usize,
    /// Steps of the chosen registration that its model called worse, rejected and retried
    /// more damped (Levenberg-Marquardt, [`crate::vgicp`]): zero on a well-posed match.
    pub rejected_steps: usize,
}

/// Why a scan could not be registered.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OdometryError {
    /// Too few points survive the range filter and downsampling.
    #[error("scan has only {0} usable points after range filtering and downsampling (need {MIN_POINTS})")]
    TooFewPoints(usize),
    /// Too few scan points fall in map voxels.
    #[error("only {0} correspondences with the map (need {MIN_POINTS}): the scan does not overlap the previous ones (a jump, or a wrong scan)")]
    LostTrack(usize),
}

/// A downsampled scan with its point covariances, ready to register.
#[derive(Clone, Debug, Default)]
pub struct PreparedScan {
    /// Points (sensor frame) [m].
    pub points: Vec<Vec3>,
    /// Regularised point covariances.
    pub covs: Vec<lidarcal_core::Mat3>,
    /// The scan's points at the start-up's fine resolution (sensor frame), for the first
    /// scans only (see [`Odometry::wants_startup_points`]); empty otherwise.
    pub fine: Vec<Vec3>,
}

/// A sweep with per-point times, range-filtered and downsampled before deskewing
/// ([`lidarcal_registration::voxel::voxel_downsample_timed`]): the odometry deskews its few
/// thousand centroids, not the sweep's tens of thousands of points, each time it has a better
/// motion (twice in the first pass, once in the second), and the sweep is read and downsampled
/// once for both passes.
#[derive(Clone, Debug, Default)]
pub struct TimedScan {
    /// Centroids (sensor frame, not deskewed) with their mean times.
    pub centroids: lidarcal_registration::voxel::TimedCentroids,
    /// The sweep's first per-point time and its span [s] (`None`: no finite time).
    pub sweep: Option<(f64, f64)>,
    /// Point covariances of the first deskewing, kept for the later ones.
    covs: Option<Vec<lidarcal_core::Mat3>>,
    /// The sweep at the start-up's fine resolution, not deskewed (see [`PreparedScan::fine`]).
    fine: Option<lidarcal_registration::voxel::TimedCentroids>,
}

impl TimedScan {
    /// The instant the deskewed scan's pose refers to, on the per-point times' clock: the
    /// sweep's middle (see [`crate::deskew`]).
    pub fn sweep_middle_s(&self) -> Option<f64> {
        self.sweep.map(|(t0, span)| t0 + 0.5 * span)
    }

    /// The time the sweep spans [s], when it spans any.
    pub fn sweep_span_s(&self) -> Option<f64> {
        self.sweep.map(|s| s.1).filter(|s| *s > 0.0)
    }
}

/// A registration and what its Hessian cannot see.
pub(crate) struct Matched {
    pub(crate) m: crate::vgicp::MapMatch,
    /// Outer products of the offsets to rival matches (other starts that matched nearly as
    /// many points but ended elsewhere), added to the motion's covariance.
    pub(crate) spread: Mat6,
}

/// Fewest scan points, and fewest correspondences with the map, a registration rests on: a
/// 6-DoF match needs several points on each of at least three non-parallel surfaces, and
/// below about 50 downsampled points a scan has lost most of its view (an empty or blocked
/// scan), so its covariance would mean nothing.
pub const MIN_POINTS: usize = 50;

/// A pass whose poses only deskew a later pass ([`Odometry::motion_only`]) registers and maps
/// every `MOTION_ONLY_POINT_STRIDE`-th point of each sweep: every other point cut the whole
/// odometry's CPU by 14%, every third by about 5% more, and the later pass's steps stay as
/// accurate (the simulated tunnel, seeds 1-20: segment drift and per-step NEES the same
/// within the seeds' spread).
const MOTION_ONLY_POINT_STRIDE: usize = 3;

/// The re-deskewed registration replaces the first when it converged on at least this
/// fraction of the first's correspondences (fewer: the new deskew moved points off the map).
const REDESKEW_KEEP_FRACTION: f64 = 0.9;

/// Odometry state for one lidar: one online pass, [`Odometry::process`] per scan (a whole
/// recording goes through [`crate::run_sequence`]).
pub struct Odometry {
    params: OdometryParams,
    map: GaussianMap,
    coarse: GaussianMap,
    threshold: AdaptiveThreshold,
    last_pose: Option<Pose>,
    last_motion: Pose,
    /// Smoothed sweep motion used for deskewing (tangent, right perturbation).
    deskew_xi: Vec6,
    /// Covariance of `last_motion` (`None` before the first motion).
    last_covariance: Option<Mat6>,
    /// How much the motion changes from scan to scan (the prediction's error).
    change: weak::ChangeModel,
    /// Covariance of the last pose's error against the map that held directions carried
    /// forward from the prediction (right perturbation; zero where the map pinned it).
    dead_reckoned: Mat6,
    /// A pass whose poses only deskew a later pass (see [`Odometry::motion_only`]).
    motion_only: bool,
    /// The first scans' fine points (see [`startup`]).
    startup: startup::Startup,
}

impl Odometry {
    /// A fresh odometry.
    pub fn new(params: OdometryParams) -> Self {
        let map = GaussianMap::new(params.map_voxel_m, params.max_points_per_voxel)
            .with_closer_view(params.closer_view_fraction);
        let coarse = GaussianMap::new(
            params.coarse_voxel_m.max(params.map_voxel_m),
            params.max_points_per_voxel * 9,
        )
        .with_closer_view(params.closer_view_fraction)
        .without_normals();
        let threshold = AdaptiveThreshold::new(
            params.initial_threshold_m,
            params.min_motion_m,
            params.max_range_m,
        );
        Self {
            params,
            map,
            coarse,
            threshold,
            last_pose: None,
            last_motion: Pose::identity(),
            deskew_xi: Vec6::zeros(),
            motion_only: false,
            last_covariance: None,
            change: Default::default(),
            dead_reckoned: Mat6::zeros(),
            startup: Default::default(),
        }
    }

    /// An odometry whose poses only serve to deskew a later pass (the first of
    /// [`crate::run_sequence`]'s two): one registration per sweep, not a second after
    /// re-deskewing with the motion just found (the later pass deskews with the velocity
    /// around the sweep instead), on every third point.
    pub fn motion_only(params: OdometryParams) -> Self {
        let odometry = Self::new(params);
        Self {
            motion_only: true,
            // Its covariances skip the normals' check, so its map needs no normals.
            map: odometry.map.clone().without_normals(),
            ..odometry
        }
    }

    /// The parameters.
    pub fn params(&self) -> &OdometryParams {
        &self.params
    }

    /// Register one scan (KISS-ICP, Algorithm 1, with VGICP correspondences); a scan with
    /// per-point times is deskewed (see [`Odometry::process_timed`]).
    pub fn process(&mut self, cloud: &PointCloud) -> Result<FrameResult, OdometryError> {
        let startup = self.wants_startup_points();
        match Self::timed(&self.params, cloud) {
            Some(mut scan) => {
                if startup {
                    scan.add_startup_points(&self.params, cloud);
                }
                self.process_timed(&mut scan)
            }
            None => {
                let mut scan = Self::prepare(&self.params, cloud);
                if startup {
                    scan.add_startup_points(&self.params, cloud);
                }
                self.process_prepared(scan)
            }
        }
    }

    /// Whether the next scan should carry its fine points ([`PreparedScan::fine`],
    /// [`TimedScan::add_startup_points`]): the first few scans of a recording, while the map
    /// is young. [`crate::run_sequence`] decides by the scan's index instead
    /// ([`Odometry::startup_scan`]), on its reader thread.
    pub fn wants_startup_points(&self) -> bool {
        self.params.startup_refine && self.startup.wants_points()
    }

    /// Whether scan `k` of a recording carries fine points (see
    /// [`Odometry::wants_startup_points`]).
    pub fn startup_scan(params: &OdometryParams, k: usize) -> bool {
        params.startup_refine && k <= startup::STARTUP_SCANS
    }

    /// Register a sweep with per-point times. It is deskewed twice: first with the smoothed
    /// velocity of the earlier scans, then, once registered, with the motion just estimated
    /// for this scan (the velocity one scan period later than KISS-ICP's constant-velocity
    /// guess), and registered again from there. The scan keeps the point covariances of its
    /// first deskewing for a later pass.
    pub(crate) fn process_timed(
        &mut self,
        scan: &mut TimedScan,
    ) -> Result<FrameResult, OdometryError> {
        let Some(last) = self.last_pose else {
            // The first sweep: no motion to deskew with (and its covariances not kept, so
            // that a second pass computes them from a deskewed sweep).
            let prepared = Self::deskew_timed(&self.params, scan, &Vec6::zeros(), false);
            return self.first_scan(prepared);
        };
        let prepared = Self::deskew_timed(&self.params, scan, &self.deskew_xi, true);
        if self.motion_only {
            let (points, covs) = (0..prepared.points.len())
                .step_by(MOTION_ONLY_POINT_STRIDE)
                .map(|i| (prepared.points[i], prepared.covs[i]))
                .unzip();
            let thin = PreparedScan {
                points,
                covs,
                fine: Vec::new(),
            };
            let first = self.match_scan(&thin, &last, None)?;
            return self.accept(thin, first, &last);
        }
        let first = self.match_scan(&prepared, &last, None)?;
        let xi = se3::log(&(last.inverse() * first.m.world_from_sensor));
        let again = Self::deskew_timed(&self.params, scan, &xi, true);
        let sigma = self.threshold.sigma_m();
        let second = self.fine(
            &again.points,
            &again.covs,
            &first.m.world_from_sensor,
            sigma,
        );
        if second.converged && second.count as f64 >= REDESKEW_KEEP_FRACTION * first.m.count as f64
        {
            let second = Matched {
                m: second,
                spread: first.spread,
            };
            self.accept(again, second, &last)
        } else {
            self.accept(prepared, first, &last)
        }
    }

    /// Register a sweep deskewed with a known motion over it (`Log` of start-to-end, right
    /// perturbation), e.g. from [`crate::velocity::body_velocities`] of a first pass: one
    /// registration, started from `start_motion` (the first pass's motion from the last
    /// registered scan to this one) when given, else from the constant-velocity guess.
    pub(crate) fn process_with_sweep_motion(
        &mut self,
        scan: &mut TimedScan,
        sweep_motion: &Vec6,
        start_motion: Option<&Pose>,
    ) -> Result<FrameResult, OdometryError> {
        let prepared = Self::deskew_timed(&self.params, scan, sweep_motion, true);
        let Some(last) = self.last_pose else {
            return self.first_scan(prepared);
        };
        let m = self.match_scan(&prepared, &last, start_motion)?;
        self.accept(prepared, m, &last)
    }

    /// Register a scan prepared by [`Odometry::prepare`].
    pub(crate) fn process_prepared(
        &mut self,
        scan: PreparedScan,
    ) -> Result<FrameResult, OdometryError> {
        let Some(last) = self.last_pose else {
            return self.first_scan(scan);
        };
        let m = self.match_scan(&scan, &last, None)?;
        self.accept(scan, m, &last)
    }

    fn first_scan(&mut self, scan: PreparedScan) -> Result<FrameResult, OdometryError> {
        let PreparedScan { points, covs, fine } = scan;
        if points.len() < MIN_POINTS {
            return Err(OdometryError::TooFewPoints(points.len()));
        }
        self.startup.add(&fine, &Pose::identity());
        self.map.insert(&points, &covs, &Pose::identity());
        self.coarse.insert(&points, &covs, &Pose::identity());
        self.last_pose = Some(Pose::identity());
        Ok(FrameResult {
            world_from_sensor: Pose::identity(),
            motion: Pose::identity(),
            covariance: Mat6::zeros(),
            points: points.len(),
            correspondences: 0,
            iterations: 0,
            converged: true,
            in_map: true,
            held_directions: 0,
            rejected_steps: 0,
        })
    }
}
