//! The odometry loop (KISS-ICP's `RegisterFrame`, with VGICP correspondences).

use crate::adaptive_threshold::AdaptiveThreshold;
use crate::deskew::deskew_to;
use crate::gaussian_map::GaussianMap;
pub use crate::params::OdometryParams;
use crate::vgicp::{clustered_covariance, register_to_map, VgicpParams};
use lidarcal_core::{se3, Mat6, PointCloud, Pose, Vec3};
use lidarcal_registration::covariances;
use lidarcal_registration::index::KdIndex;
use lidarcal_registration::voxel::voxel_downsample_centroid_filtered;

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
}

/// A registration and what its Hessian cannot see.
struct Matched {
    m: crate::vgicp::MapMatch,
    /// Outer products of the offsets to rival matches (other starts that matched nearly as
    /// many points but ended elsewhere), added to the motion's covariance.
    spread: Mat6,
}

/// Fewest scan points, and fewest correspondences with the map, a registration rests on: a
/// 6-DoF match needs several points on each of at least three non-parallel surfaces, and
/// below about 50 downsampled points a scan has lost most of its view (an empty or blocked
/// scan), so its covariance would mean nothing.
pub const MIN_POINTS: usize = 50;

/// The fine stage stops when its step (norm of the right perturbation, metres and radians
/// alike) is below this: 0.1 mm / 0.006 deg, far below a step's noise.
const FINE_STEP_TOL: f64 = 1e-4;

/// The coarse stage only has to bring the match into the fine stage's basin: a few
/// iterations, a loose tolerance (1 mm / 0.06 deg) and a quarter of the points suffice.
const COARSE_MAX_ITERATIONS: usize = 10;
/// See [`COARSE_MAX_ITERATIONS`].
const COARSE_STEP_TOL: f64 = 1e-3;
/// See [`COARSE_MAX_ITERATIONS`]: every `COARSE_POINT_STRIDE`-th point.
const COARSE_POINT_STRIDE: usize = 4;
/// A coarse match on fewer correspondences than this is ignored (the fine stage starts from
/// the unrefined guess instead).
const COARSE_MIN_CORRESPONDENCES: usize = 20;

/// The re-deskewed registration replaces the first when it converged on at least this
/// fraction of the first's correspondences (fewer: the new deskew moved points off the map).
const REDESKEW_KEEP_FRACTION: f64 = 0.9;

/// A rival match counts when it matched at least this fraction of the chosen one's points.
const RIVAL_MATCH_FRACTION: f64 = 0.9;

/// Weight of the newest motion in the smoothed deskew velocity.
const DESKEW_SMOOTHING: f64 = 0.5;

/// Below this fraction of scan points matched (or without convergence, or when the result is
/// more than 3 sigma from the prediction), the registration is also tried from the last pose
/// (zero motion).
const FALLBACK_MATCH_FRACTION: f64 = 0.9;

/// Odometry state for one lidar.
pub struct Odometry {
    params: OdometryParams,
    map: GaussianMap,
    coarse: GaussianMap,
    threshold: AdaptiveThreshold,
    last_pose: Option<Pose>,
    last_motion: Pose,
    /// Smoothed sweep motion used for deskewing (tangent, right perturbation).
    deskew_xi: lidarcal_core::Vec6,
}

impl Odometry {
    /// A fresh odometry.
    pub fn new(params: OdometryParams) -> Self {
        let map = GaussianMap::new(params.map_voxel_m, params.max_points_per_voxel);
        let coarse = GaussianMap::new(
            params.coarse_voxel_m.max(params.map_voxel_m),
            params.max_points_per_voxel * 9,
        );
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
            deskew_xi: lidarcal_core::Vec6::zeros(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &OdometryParams {
        &self.params
    }

    /// The instant a scan's pose refers to, relative to the scan's per-point time origin: the
    /// sweep's middle when the scan is deskewed (see [`crate::deskew`]), else `None` (the
    /// stamp).
    pub fn sweep_middle_s(params: &OdometryParams, cloud: &PointCloud) -> Option<f64> {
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
    pub fn needs_deskew(params: &OdometryParams, cloud: &PointCloud) -> bool {
        params.deskew && cloud.time_s.is_some()
    }

    /// Range filter, downsampling and point covariances of a scan that needs no deskewing:
    /// independent of the odometry state, so it can run ahead on another thread.
    pub fn prepare(params: &OdometryParams, cloud: &PointCloud) -> PreparedScan {
        Self::prepare_points(params, &cloud.points)
    }

    fn prepare_points(params: &OdometryParams, raw: &[Vec3]) -> PreparedScan {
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
    fn deskew_and_prepare(&self, cloud: &PointCloud, xi: &lidarcal_core::Vec6) -> PreparedScan {
        match (&cloud.time_s, self.last_pose.is_some()) {
            (Some(t), true) if self.params.deskew => {
                let points = deskew_to(&cloud.points, t, xi, 0.5);
                Self::prepare_points(&self.params, &points)
            }
            _ => Self::prepare(&self.params, cloud),
        }
    }

    fn fine_params(&self, sigma: f64) -> VgicpParams {
        VgicpParams {
            max_correspondence_m: 3.0 * sigma,
            kernel_scale_m2: (sigma / 3.0).powi(2),
            max_iterations: self.params.max_iterations,
            step_tol: FINE_STEP_TOL,
        }
    }

    fn fine(
        &self,
        points: &[Vec3],
        covs: &[lidarcal_core::Mat3],
        start: &Pose,
        sigma: f64,
    ) -> crate::vgicp::MapMatch {
        register_to_map(&self.map, points, covs, start, &self.fine_params(sigma))
    }

    fn coarse_to_fine(
        &self,
        points: &[Vec3],
        covs: &[lidarcal_core::Mat3],
        start: &Pose,
        sigma: f64,
    ) -> crate::vgicp::MapMatch {
        let start = if self.params.coarse_voxel_m > 0.0 {
            let cv = self.coarse.voxel_m();
            let cp = VgicpParams {
                max_correspondence_m: (3.0 * sigma).max(cv),
                kernel_scale_m2: (cv / 3.0).powi(2),
                max_iterations: COARSE_MAX_ITERATIONS,
                step_tol: COARSE_STEP_TOL,
            };
            let (sp, sc): (Vec<Vec3>, Vec<lidarcal_core::Mat3>) = (0..points.len())
                .step_by(COARSE_POINT_STRIDE)
                .map(|i| (points[i], covs[i]))
                .unzip();
            let c = register_to_map(&self.coarse, &sp, &sc, start, &cp);
            if c.count >= COARSE_MIN_CORRESPONDENCES {
                c.world_from_sensor
            } else {
                *start
            }
        } else {
            *start
        };
        self.fine(points, covs, &start, sigma)
    }

    /// Register one scan (KISS-ICP, Algorithm 1, with VGICP correspondences).
    ///
    /// A scan with per-point times is deskewed twice: first with the smoothed velocity of the
    /// earlier scans, then, once registered, with the motion just estimated for this scan
    /// (the velocity one scan period later than KISS-ICP's constant-velocity guess), and
    /// registered again from there.
    pub fn process(&mut self, cloud: &PointCloud) -> Result<FrameResult, OdometryError> {
        let scan = self.deskew_and_prepare(cloud, &self.deskew_xi);
        let (Some(last), Some(_), true) = (self.last_pose, &cloud.time_s, self.params.deskew)
        else {
            return self.process_prepared(scan);
        };
        let first = self.match_scan(&scan, &last)?;
        let xi = se3::log(&(last.inverse() * first.m.world_from_sensor));
        let again = self.deskew_and_prepare(cloud, &xi);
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
            self.accept(scan, first, &last)
        }
    }

    /// Register a scan deskewed with a known motion over its sweep (`Log` of start-to-end,
    /// right perturbation), e.g. from [`crate::velocity::body_velocities`] of a first pass:
    /// one registration, no constant-velocity guess.
    pub fn process_with_sweep_motion(
        &mut self,
        cloud: &PointCloud,
        sweep_motion: &lidarcal_core::Vec6,
    ) -> Result<FrameResult, OdometryError> {
        let scan = match &cloud.time_s {
            Some(t) if self.params.deskew => Self::prepare_points(
                &self.params,
                &deskew_to(&cloud.points, t, sweep_motion, 0.5),
            ),
            _ => Self::prepare(&self.params, cloud),
        };
        self.process_prepared(scan)
    }

    /// The time a scan's sweep spans (first to last finite per-point time) [s], if it has times.
    pub fn sweep_span_s(cloud: &PointCloud) -> Option<f64> {
        let t = cloud.time_s.as_ref()?;
        let (lo, hi) = t
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        (hi > lo).then_some(hi - lo)
    }

    /// Register a scan prepared by [`Odometry::prepare`].
    pub fn process_prepared(&mut self, scan: PreparedScan) -> Result<FrameResult, OdometryError> {
        let Some(last) = self.last_pose else {
            return self.first_scan(scan);
        };
        let m = self.match_scan(&scan, &last)?;
        self.accept(scan, m, &last)
    }

    fn first_scan(&mut self, scan: PreparedScan) -> Result<FrameResult, OdometryError> {
        let PreparedScan { points, covs } = scan;
        if points.len() < MIN_POINTS {
            return Err(OdometryError::TooFewPoints(points.len()));
        }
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
        })
    }

    /// Match a scan against the map, from the constant-velocity prediction (KISS-ICP).
    fn match_scan(&self, scan: &PreparedScan, last: &Pose) -> Result<Matched, OdometryError> {
        let (points, covs) = (&scan.points, &scan.covs);
        if points.len() < MIN_POINTS {
            return Err(OdometryError::TooFewPoints(points.len()));
        }
        // Constant-velocity prediction and the adaptive threshold (eq. 6).
        let prediction = last * self.last_motion;
        let sigma = self.threshold.sigma_m();
        // The fine map from the prediction first. When that match is poor (a jerky motion
        // can make the constant-velocity prediction worse than no motion at all), also go
        // coarse to fine, from the prediction and from the last pose, and keep the best match.
        // The coarse map's wide voxels catch a poor start but blur a narrow space (in a 6 m
        // tunnel 3 m voxels mix floor and walls), so it is a fallback, not the first try.
        let fine = self.fine(points, covs, &prediction, sigma);
        let poor = |m: &crate::vgicp::MapMatch| {
            self.threshold
                .model_error(&(prediction.inverse() * m.world_from_sensor))
                > 3.0 * sigma
                || (m.count as f64) < FALLBACK_MATCH_FRACTION * points.len() as f64
                || !m.converged
        };
        let m = if poor(&fine) {
            let mut candidates = vec![fine];
            for start in [prediction, *last] {
                candidates.push(self.coarse_to_fine(points, covs, &start, sigma));
            }
            let best = (0..candidates.len())
                .max_by_key(|&k| candidates[k].count)
                .unwrap_or(0);
            let m = candidates.swap_remove(best);
            // Matches nearly as good that ended elsewhere: the scan does not tell them apart
            // (a tunnel along its axis, a lidar that sees one wall), whatever the Hessian says.
            let rivals = candidates
                .iter()
                .filter(|c| c.count as f64 >= RIVAL_MATCH_FRACTION * m.count as f64)
                .map(|c| se3::log(&(m.world_from_sensor.inverse() * c.world_from_sensor)));
            let spread = rivals.map(|d| d * d.transpose()).sum::<Mat6>();
            Matched { m, spread }
        } else {
            Matched {
                m: fine,
                spread: Mat6::zeros(),
            }
        };
        if m.m.count < MIN_POINTS {
            return Err(OdometryError::LostTrack(m.m.count));
        }
        Ok(m)
    }

    /// Take a match: the pose, its covariance, the map and the motion models.
    fn accept(
        &mut self,
        scan: PreparedScan,
        matched: Matched,
        last: &Pose,
    ) -> Result<FrameResult, OdometryError> {
        let PreparedScan { points, covs } = scan;
        let Matched { m, spread } = matched;
        // The registration's parameters, before this match updates the threshold.
        let fine_params = self.fine_params(self.threshold.sigma_m());
        let last = *last;
        let prediction = last * self.last_motion;
        // Renormalise: the odometry recursion (prediction from the last motion, motion from the
        // last pose) amplifies a quaternion's rounding error by 1 + sqrt(2) per frame.
        let mut pose = m.world_from_sensor;
        pose.rotation.renormalize();
        let mut motion = last.inverse() * pose;
        motion.rotation.renormalize();
        self.threshold
            .update(&(prediction.inverse() * pose), &motion);
        // Covariance of the motion: the scan-to-map residuals clustered by map voxel (see
        // `clustered_covariance`), or, if that fails, the Hessian scaled by the residual noise.
        let base = clustered_covariance(&self.map, &points, &covs, &pose, &fine_params)
            .unwrap_or_else(|| {
                let sigma2 = m.chi2 / (m.count as f64 - 6.0).max(1.0);
                lidarcal_core::covariance_from_information(&m.information) * sigma2
            });
        // What the Hessian cannot see is added: rival matches that ended elsewhere, and, when
        // the iteration limit stopped a match that still moved, its last step (an oscillating
        // match is uncertain by about that much).
        let unconverged = if m.converged {
            Mat6::zeros()
        } else {
            m.last_step * m.last_step.transpose()
        };
        let covariance = base * self.params.covariance_inflation + spread + unconverged;
        // A doubtful match (rivals that ended elsewhere, an iteration that still moved) is
        // kept out of the map: a pose a few degrees off would otherwise put a tilted copy of
        // the walls into the map, and the next scans would match it (on the simulated tunnel
        // that is how the occluded lidar's worst drift came about).
        let doubt_rad = (spread + unconverged)
            .fixed_view::<3, 3>(3, 3)
            .trace()
            .max(0.0)
            .sqrt();
        let in_map = !(self.params.doubtful_match_deg > 0.0
            && doubt_rad > self.params.doubtful_match_deg.to_radians());
        if in_map {
            self.map.insert(&points, &covs, &pose);
            self.map
                .prune(&pose.translation.vector, self.params.max_range_m);
            if self.params.coarse_voxel_m > 0.0 {
                self.coarse.insert(&points, &covs, &pose);
                self.coarse
                    .prune(&pose.translation.vector, self.params.max_range_m);
            }
        }
        self.last_motion = motion;
        // Deskew with a smoothed velocity, updated only by converged matches that are in the
        // map, so that one poor estimate does not distort the next sweep and feed on itself.
        if m.converged && in_map {
            self.deskew_xi =
                self.deskew_xi * (1.0 - DESKEW_SMOOTHING) + se3::log(&motion) * DESKEW_SMOOTHING;
        }
        self.last_pose = Some(pose);
        Ok(FrameResult {
            world_from_sensor: pose,
            motion,
            covariance,
            points: points.len(),
            correspondences: m.count,
            converged: m.converged,
            iterations: m.iterations,
            in_map,
        })
    }
}
