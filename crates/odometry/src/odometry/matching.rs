//! The scan-to-map match: the fine map from the constant-velocity prediction, and, when that
//! match is poor, coarse to fine from the prediction and from the last pose, keeping the best
//! and counting the rivals.

use super::{Matched, Odometry, OdometryError, PreparedScan, MIN_POINTS};
use crate::vgicp::{register_to_map, VgicpParams};
use lidarcal_core::{se3, Mat6, Pose, Vec3};

/// The fine stage stops when its step (norm of the right perturbation, metres and radians
/// alike) is below this: 0.3 mm / 0.017 deg, far below a step's noise (1-5 mm, 0.02-0.3
/// deg on the simulated tunnel); 0.1 mm cost 3% more CPU for no better steps.
const FINE_STEP_TOL: f64 = 3e-4;
/// A pass whose poses only deskew a later one ([`Odometry::motion_only`]) stops at 1 mm /
/// 0.06 deg: over a 0.1 s sweep that moves a deskewed point by far less than its noise.
const MOTION_ONLY_STEP_TOL: f64 = 1e-3;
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
/// A rival match counts when it matched at least this fraction of the chosen one's points.
const RIVAL_MATCH_FRACTION: f64 = 0.9;
/// Below this fraction of scan points matched (or without convergence, or when the result is
/// more than 3 sigma from the prediction), the registration is also tried from the last pose
/// (zero motion).
const FALLBACK_MATCH_FRACTION: f64 = 0.9;

impl Odometry {
    pub(super) fn fine_params(&self, sigma: f64) -> VgicpParams {
        VgicpParams {
            max_correspondence_m: 3.0 * sigma,
            kernel_scale_m2: (sigma / 3.0).powi(2),
            max_iterations: self.params.max_iterations,
            step_tol: if self.motion_only {
                MOTION_ONLY_STEP_TOL
            } else {
                FINE_STEP_TOL
            },
            parallel: self.params.parallel,
        }
    }

    pub(super) fn fine(
        &self,
        points: &[Vec3],
        covs: &[lidarcal_core::Mat3],
        start: &Pose,
        sigma: f64,
    ) -> crate::vgicp::MapMatch {
        register_to_map(&self.map, points, covs, start, &self.fine_params(sigma))
    }

    pub(super) fn coarse_to_fine(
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
                parallel: self.params.parallel,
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

    /// Match a scan against the map, from the constant-velocity prediction (KISS-ICP), or
    /// from `last * start_motion` when an earlier pass has measured this scan's motion (the
    /// prediction still judges the match and the adaptive threshold: see `accept`).
    pub(super) fn match_scan(
        &self,
        scan: &PreparedScan,
        last: &Pose,
        start_motion: Option<&Pose>,
    ) -> Result<Matched, OdometryError> {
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
        let start = start_motion.map_or(prediction, |m| last * m);
        let fine = self.fine(points, covs, &start, sigma);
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
}
