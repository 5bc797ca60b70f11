//! Taking a match: the motion's covariance (clustered residuals, inflation, rival matches, an
//! unfinished iteration), whether the scan enters the map, and the motion models' update.

use super::weak::{hold_weak_directions, weaken_to_normals};
use super::{FrameResult, Matched, Odometry, OdometryError, PreparedScan};
use crate::vgicp::clustered_covariance_kept;
use lidarcal_core::{se3, Mat6, Pose};

/// Weight of the newest motion in the smoothed deskew velocity.
const DESKEW_SMOOTHING: f64 = 0.5;

impl Odometry {
    /// Take a match: the pose, its covariance, the map and the motion models.
    pub(super) fn accept(
        &mut self,
        scan: PreparedScan,
        matched: Matched,
        last: &Pose,
    ) -> Result<FrameResult, OdometryError> {
        let PreparedScan { points, covs, fine } = scan;
        let Matched { m, spread } = matched;
        let m = self.refine_at_startup(&fine, m);
        // The registration's parameters, before this match updates the threshold.
        let fine_params = self.fine_params(self.threshold.sigma_m());
        let last = *last;
        let prediction = last * self.last_motion;
        // Renormalise: the odometry recursion (prediction from the last motion, motion from the
        // last pose) amplifies a quaternion's rounding error by 1 + sqrt(2) per frame.
        let mut pose = m.world_from_sensor;
        pose.rotation.renormalize();
        let measured_motion = {
            let mut m = last.inverse() * pose;
            m.rotation.renormalize();
            m
        };
        self.threshold
            .update(&(prediction.inverse() * pose), &measured_motion);
        // Covariance of the motion: the scan-to-map residuals clustered by map voxel (see
        // `clustered_covariance`), or, if that fails, the Hessian scaled by the residual noise.
        // (A pass whose poses only deskew a later one does without the normals' check.)
        let clustered = clustered_covariance_kept(
            &self.map,
            &points,
            &covs,
            &m,
            &fine_params,
            !self.motion_only,
        );
        let base = clustered.map(|c| c.covariance).unwrap_or_else(|| {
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
        let floor = self.params.covariance_floor_deg.to_radians().powi(2);
        let mut stated = base * self.params.covariance_inflation + spread + unconverged;
        for k in 3..6 {
            stated[(k, k)] += floor;
        }
        // Where the surfaces' normals say less than that (a corridor's axis, a round tunnel's
        // roll), the statement is raised to what they say: the match is weak there.
        let (stated, no_information) = match clustered.and_then(|c| c.normal_information) {
            Some(normal_information) => {
                let w = weaken_to_normals(&stated, &normal_information);
                (w.covariance, w.no_information)
            }
            None => (stated, Mat6::zeros()),
        };
        // Where the match is weaker than the motion prediction, the prediction holds.
        // (Not at the first motion: no velocity to predict it with.) The prediction repeats
        // the last motion, so it is as uncertain as that motion, and by a change of velocity.
        let cap = (
            self.params.prediction_sigma_m,
            self.params.prediction_sigma_deg.to_radians(),
        );
        let prior = self
            .last_covariance
            .map(|c| c + self.change.covariance(cap.0, cap.1))
            .filter(|_| cap.0 > 0.0);
        let held =
            hold_weak_directions(&pose, &stated, &prediction, prior.as_ref(), &no_information);
        if self.last_covariance.is_some() && m.converged {
            self.change
                .update(&se3::log(&(prediction.inverse() * pose)));
        }
        let mut pose = held.pose;
        pose.rotation.renormalize();
        let mut motion = last.inverse() * pose;
        motion.rotation.renormalize();
        // The last pose's dead-reckoned error (what held directions accumulated since the map
        // last pinned them) enters this motion where this match pins the pose again: the
        // pose comes back to the map and the step absorbs the error (a corridor's boxes
        // coming into view after a stretch held to the prediction: a 4 cm step error at a
        // stated 1.6 mm). Where this match holds too, the error stays in the pose and grows
        // by the prediction's uncertainty.
        let to_here = se3::adjoint(&motion.inverse());
        let carried = to_here * self.dead_reckoned * to_here.transpose();
        let g = held.pinning;
        let covariance = held.covariance + g * carried * g.transpose();
        let covariance = (covariance + covariance.transpose()) * 0.5;
        let free = Mat6::identity() - g;
        let grown = free * (carried + prior.unwrap_or_else(Mat6::zeros)) * free.transpose();
        self.dead_reckoned = (grown + grown.transpose()) * 0.5;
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
            self.startup.add(&fine, &pose);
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
        self.last_covariance = Some(covariance);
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
            held_directions: held.directions,
            rejected_steps: m.rejected_steps,
        })
    }
}
