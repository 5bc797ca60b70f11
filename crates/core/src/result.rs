//! The calibration result schema (`result.json`), shared by every command.
//!
//! `translation_m` and `rotation_xyzw` are the child's pose in the parent's frame
//! (`p_parent = R p_child + t`): what a ROS `static_transform_publisher` with that parent and
//! child takes. The covariance is of a right perturbation, order x y z rx ry rz.

use crate::{Mat6, Pose};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// A direction of the extrinsic that the data do not determine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnobservableDirection {
    /// Unit 6-vector (x y z rx ry rz) in the axes of `frame`, the frame the label names (the
    /// parent's: where `translation_m` lives).
    pub direction: [f64; 6],
    /// The frame `direction` is expressed in.
    #[serde(default)]
    pub frame: String,
    /// The same direction in the covariance's coordinates (right perturbation, the child's
    /// frame): `covariance` along it is the variance held there.
    #[serde(default)]
    pub perturbation: [f64; 6],
    /// Human-readable name, e.g. "translation along z of lidar_a".
    pub label: String,
    /// Why the data cannot determine it.
    pub reason: String,
}

/// Which parts of the extrinsic the motion determines.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Observability {
    /// True when at least one direction is unobservable.
    pub degenerate: bool,
    /// The directions kept at the initial guess or the prior.
    pub unobservable: Vec<UnobservableDirection>,
    /// Eigenvalues of the information matrix, ascending (units 1/m^2 and 1/rad^2 mixed).
    pub information_eigenvalues: [f64; 6],
}

/// How the motion pairs were used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairCounts {
    /// Pairs that entered the final estimate.
    pub used: usize,
    /// Pairs whose motion covariance exceeded the threshold (the seed's r_i test).
    pub rejected_by_covariance: usize,
    /// Pairs rejected by sample consensus or the robust re-weighting.
    pub rejected_as_outliers: usize,
    /// Pairs with too little rotation to inform the estimate.
    pub uninformative: usize,
}

/// Root-mean-square of the loop residual `B_i X A_i^-1` against X.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopStats {
    /// Unweighted RMSE of the rotation residual [rad].
    pub rmse_rot_rad: f64,
    /// Unweighted RMSE of the translation residual [m].
    pub rmse_trans_m: f64,
    /// RMSE with each pair weighted by its inverse variance [rad].
    pub weighted_rmse_rot: f64,
    /// RMSE with each pair weighted by its inverse variance [m].
    pub weighted_rmse_trans: f64,
}

/// The seed's evaluation table: final numbers at the top level, initial and final below.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopConsistency {
    /// Final unweighted rotation RMSE [rad].
    pub rmse_rot_rad: f64,
    /// Final unweighted translation RMSE [m].
    pub rmse_trans_m: f64,
    /// Final weighted rotation RMSE [rad].
    pub weighted_rmse_rot: f64,
    /// Final weighted translation RMSE [m].
    pub weighted_rmse_trans: f64,
    /// At the initial guess.
    pub initial: LoopStats,
    /// At the final estimate.
    pub r#final: LoopStats,
}

/// A pose in the result schema's units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseJson {
    /// Child origin in the parent frame [m].
    pub translation_m: [f64; 3],
    /// Child orientation in the parent frame, quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
}

fn zero_covariance() -> [[f64; 6]; 6] {
    [[0.0; 6]; 6]
}

fn zero_covariance7() -> [[f64; 7]; 7] {
    [[0.0; 7]; 7]
}

/// `result.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    /// Parent frame name, e.g. "lidar_a".
    pub parent_frame: String,
    /// Child frame name, e.g. "lidar_b".
    pub child_frame: String,
    /// Child origin in the parent frame [m].
    pub translation_m: [f64; 3],
    /// Child orientation in the parent frame, quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
    /// The same rotation as roll, pitch, yaw [deg] (R = Rz(yaw) Ry(pitch) Rx(roll)).
    pub rotation_rpy_deg: [f64; 3],
    /// d such that a stamp t on the child's clock is time t - d on the parent's clock [s].
    pub time_offset_s: f64,
    /// Standard deviation of `time_offset_s` [s]: 0 when it was given rather than estimated.
    #[serde(default)]
    pub time_offset_std_s: f64,
    /// The coarse clock offset, the lag at which the two trajectories' angular speeds
    /// correlate best [s], when it was searched (the start of the joint estimate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_offset_coarse_s: Option<f64>,
    /// b's clock rate against a's, when the offset was estimated: tested always, and estimated
    /// (the offset then stated at its reference time) when the data show one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_rate: Option<ClockRateJson>,
    /// A jump of b's clock during the recording, when the offset was estimated: tested always,
    /// and estimated (the offset then stated after it) when the data show one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_jump: Option<ClockJumpJson>,
    /// What estimating b's clock cost the extrinsic: its uncertainty with the clock estimated
    /// (`covariance`) against what it would be with the clock known. Absent when the clock
    /// was given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_cost: Option<ClockCostJson>,
    /// 6x6 covariance, order x y z rx ry rz, of the right perturbation
    /// `parent_from_child * Exp(xi)`: both blocks in the axes of `covariance_frame`.
    pub covariance: [[f64; 6]; 6],
    /// The frame whose axes `covariance` is in: the child's (a right perturbation).
    #[serde(default)]
    pub covariance_frame: String,
    /// The covariance a ROS `geometry_msgs/PoseWithCovariance` carries for this pose in the
    /// parent frame: translation along the parent's axes, rotation about the parent's fixed
    /// axes, order x y z rot_x rot_y rot_z ([`crate::Extrinsic::covariance_in_parent`]).
    #[serde(default = "zero_covariance")]
    pub covariance_ros: [[f64; 6]; 6],
    /// 7x7 covariance of the extrinsic's right perturbation and the clock offset, order x y z
    /// rx ry rz dt (the extrinsic's block is `covariance`).
    #[serde(default = "zero_covariance7")]
    pub covariance_with_time: [[f64; 7]; 7],
    /// What the data determine.
    pub observability: Observability,
    /// The solver used.
    pub method: String,
    /// Pair bookkeeping.
    pub pairs: PairCounts,
    /// Loop consistency, initial and final.
    pub loop_consistency: LoopConsistency,
    /// The initial guess (where unobservable directions are held when no prior is given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_guess: Option<PoseJson>,
    /// The shortest span of the motion pairs [s] (0: consecutive poses), as given or chosen
    /// from the data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair_interval_s: Option<f64>,
    /// What the run skipped, fixed or doubted (the summary's warnings), for a reader of the file.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// What the run did as a matter of course (poses interpolated, a pose at the edge
    /// skipped): the log's, not the terminal's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notices: Vec<String>,
    /// The map refinement's own estimate, before it was fused with the motion's (`calibrate`
    /// with both lidars' scans): where the two disagree by more than their uncertainties,
    /// one of them is biased.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_refinement: Option<MapEstimateJson>,
    /// The mount changed during the recording (`calibrate`'s windows): when, and the mounts
    /// before and after. The result above is the mount after it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount_change: Option<MountChangeJson>,
}

/// An estimate over a span of the recording (a window, or the part before or after a change
/// of the mount).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpanEstimateJson {
    /// The span [s, the reference's clock].
    pub start_s: f64,
    /// Its end [s].
    pub end_s: f64,
    /// Child origin in the parent frame [m].
    pub translation_m: [f64; 3],
    /// Child orientation in the parent frame, quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
    /// The same as roll, pitch, yaw [deg].
    pub rotation_rpy_deg: [f64; 3],
    /// The clock offset [s].
    pub time_offset_s: f64,
    /// Standard deviations of x y z [m] and of the rotation about the parent's x y z [deg],
    /// and of the offset [s].
    pub std: [f64; 7],
    /// Covariance of x y z rx ry rz (right perturbation, the child's frame) and the offset.
    pub covariance_with_time: [[f64; 7]; 7],
    /// Motion pairs and keyframes it rests on.
    pub pairs: usize,
    /// Keyframes.
    pub keyframes: usize,
}

/// A change of the mount during the recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MountChangeJson {
    /// When [s, the reference's clock] ...
    pub at_s: f64,
    /// ... and the range of times the data allow.
    pub at_range_s: [f64; 2],
    /// The mount before (from the recording's start to the range's start) ...
    pub before: SpanEstimateJson,
    /// ... and after (from the range's end): the result.
    pub after: SpanEstimateJson,
    /// How far the child's origin moved, in the parent's axes [m].
    pub translation_change_m: [f64; 3],
    /// How it turned: the rotation vector of `R_after R_before^T`, the parent's axes [deg].
    pub rotation_change_deg: [f64; 3],
    /// The axes that moved beyond 3 sigma of the difference ("rotation about x of lidar_a").
    pub moved: Vec<String>,
    /// The test's statistic, its threshold and the chance of so large a one under one mount.
    pub statistic: f64,
    /// Threshold.
    pub threshold: f64,
    /// p-value.
    pub p_value: f64,
}

/// b's clock rate against a's: b's stamp `t` was taken at `t - offset - rate (t - offset -
/// reference)` on a's clock, the offset `time_offset_s` at `reference_time_s` (a's clock).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClockRateJson {
    /// How fast b's clock gains on a's [parts per million]: its offset grows by this many
    /// microseconds a second. Zero when not estimated.
    pub rate_ppm: f64,
    /// Its standard deviation [ppm]; when not estimated, that of the test.
    pub rate_std_ppm: f64,
    /// The rate the test measured (estimated or not) [ppm].
    pub measured_ppm: f64,
    /// The time at which `time_offset_s` holds [s, a's clock].
    pub reference_time_s: f64,
    /// The data showed a rate (beyond 3.29 standard deviations), and it was estimated with the
    /// offset and the extrinsic; `false`: the clocks run alike within the test's resolution,
    /// and the offset is one constant.
    pub estimated: bool,
    /// The offset measured in windows of the recording, each on its own: their chi-square
    /// about a line in time over its degrees of freedom (1 where the motion noise explains
    /// their scatter). The offset's and the rate's variances are raised by it when above 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_scatter: Option<f64>,
}

/// How much estimating b's clock widened the extrinsic's uncertainty: the marginal covariance
/// (the clock estimated, as `covariance` states it) against the conditional one (the clock
/// known).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClockCostJson {
    /// Root of the rotation variances, marginal over conditional (1: no cost).
    pub rotation_ratio: f64,
    /// Root of the translation variances, marginal over conditional.
    pub translation_ratio: f64,
    /// The direction of the extrinsic the clock widened the most, in the parent's axes
    /// (x y z rx ry rz, unit length).
    pub most_widened_direction: [f64; 6],
    /// What that direction is, in words.
    pub most_widened_label: String,
    /// Its standard deviation, marginal over conditional.
    pub most_widened_ratio: f64,
}

/// A jump of b's clock against a's: b's stamps before `at_s` (a's clock) carry the offset
/// `time_offset_s - size_ms / 1000`, those after it `time_offset_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClockJumpJson {
    /// How far b's clock jumped ahead [ms]. Zero when not estimated.
    pub size_ms: f64,
    /// Its standard deviation [ms]; when not estimated, that of the test at `at_s`.
    pub size_std_ms: f64,
    /// The jump the test measured at `at_s` (estimated or not) [ms].
    pub measured_ms: f64,
    /// The likeliest time of the jump [s, a's clock].
    pub at_s: f64,
    /// The times the data do not tell from `at_s` [s, a's clock].
    pub at_range_s: [f64; 2],
    /// The data showed a jump (beyond 4 standard deviations at its likeliest time, and beyond
    /// 3.29 with a clock rate free beside it), and it was estimated with the offset and the
    /// extrinsic; `false`: one constant offset.
    pub estimated: bool,
    /// The data showed a jump, or a change of the offset they cannot tell from one, estimated
    /// or not; shown but not estimated: the data do not say when (its time range touches more
    /// than half of the motion pairs) or whether a clock rate explains the change as well,
    /// and neither the jump nor a rate is estimated (the offset's std holds the change).
    #[serde(default)]
    pub shown: bool,
}

/// The map refinement's own estimate of an extrinsic and clock offset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapEstimateJson {
    /// Keyframes tried.
    pub keyframes: usize,
    /// Keyframes in the estimate.
    pub used: usize,
    /// Keyframes down-weighted as outliers.
    pub outliers: usize,
    /// Child origin in the parent frame [m].
    pub translation_m: [f64; 3],
    /// Child orientation in the parent frame, quaternion x y z w.
    pub rotation_xyzw: [f64; 4],
    /// Standard deviations, x y z [m] and rx ry rz [rad] (right perturbation), systematic
    /// floors included.
    pub std: [f64; 6],
    /// The clock offset the keyframes determine [s] (the result's convention).
    pub time_offset_s: f64,
    /// Its standard deviation [s] (large where the reference's velocity hardly varies).
    pub time_offset_std_s: f64,
    /// The squared Mahalanobis distance between the motion's estimate and this one, under
    /// the sum of their covariances, over `directions` (chi-square with as many degrees of
    /// freedom when both are honest).
    #[serde(default)]
    pub disagreement: f64,
    /// The directions both determine.
    #[serde(default)]
    pub directions: usize,
    /// The factor the motion's covariance was scaled by before the fusion: `disagreement /
    /// directions` when that exceeds 1 (Birge's ratio), else 1; 0 (with `directions` 0) when
    /// the motion's answer was set aside: the map's search found the extrinsic in another
    /// basin, and the result is the map's alone.
    #[serde(default = "one")]
    pub motion_scale: f64,
    /// Which of the result's parts came from the motion and which from the lidars' overlap
    /// (the map): for x y z roll pitch yaw (the parent's axes) and the clock offset, the share
    /// of the fused information the map gave, 0 (the motion's alone) to 1 (the map's alone);
    /// -1 where neither determined it (see `observability`).
    #[serde(default)]
    pub overlap_share: [f64; 7],
}

/// The words for a part whose information came `share` from the overlap (see
/// [`MapEstimateJson::overlap_share`]).
pub fn source_of(share: f64) -> &'static str {
    if share >= 0.9 {
        "overlap"
    } else if share <= 0.1 {
        "motion"
    } else {
        "motion and overlap"
    }
}

fn one() -> f64 {
    1.0
}

impl CalibrationResult {
    /// The first field holding a NaN or an infinity, if any: such a result must not be
    /// printed or written (a NaN variance prints as `± 0.0000`).
    pub fn non_finite_field(&self) -> Option<&'static str> {
        let bad = |v: &[f64]| v.iter().any(|x| !x.is_finite());
        let flat = |m: &[[f64; 6]; 6]| m.iter().flatten().copied().collect::<Vec<f64>>();
        if bad(&self.translation_m) {
            Some("translation")
        } else if bad(&self.rotation_xyzw) || bad(&self.rotation_rpy_deg) {
            Some("rotation")
        } else if bad(&[self.time_offset_s, self.time_offset_std_s]) {
            Some("clock offset")
        } else if bad(&flat(&self.covariance)) || bad(&flat(&self.covariance_ros)) {
            Some("covariance")
        } else if bad(&self
            .covariance_with_time
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<_>>())
        {
            Some("covariance with the clock offset")
        } else {
            None
        }
    }

    /// A result for `parent_from_child` with empty diagnostics.
    pub fn new(parent: &str, child: &str, parent_from_child: &Pose, method: &str) -> Self {
        let q = parent_from_child.rotation;
        let (roll, pitch, yaw) = q.euler_angles();
        let t = parent_from_child.translation.vector;
        Self {
            parent_frame: parent.to_string(),
            child_frame: child.to_string(),
            translation_m: [t.x, t.y, t.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
            rotation_rpy_deg: [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()],
            time_offset_s: 0.0,
            time_offset_std_s: 0.0,
            time_offset_coarse_s: None,
            covariance: [[0.0; 6]; 6],
            covariance_with_time: [[0.0; 7]; 7],
            covariance_frame: child.to_string(),
            covariance_ros: [[0.0; 6]; 6],
            observability: Observability::default(),
            method: method.to_string(),
            pairs: PairCounts::default(),
            loop_consistency: LoopConsistency::default(),
            initial_guess: None,
            pair_interval_s: None,
            clock_rate: None,
            clock_jump: None,
            clock_cost: None,
            warnings: Vec::new(),
            notices: Vec::new(),
            map_refinement: None,
            mount_change: None,
        }
    }

    /// A result for an extrinsic: its frames, pose, covariance and clock offset, with empty
    /// diagnostics.
    pub fn from_extrinsic(e: &crate::Extrinsic, method: &str) -> Self {
        let mut res = Self::new(
            &e.frames.parent,
            &e.frames.child,
            &e.parent_from_child,
            method,
        );
        res.set_covariance(&e.covariance);
        let ros = e.covariance_in_parent();
        for r in 0..6 {
            for c in 0..6 {
                res.covariance_ros[r][c] = ros[(r, c)];
            }
        }
        res.time_offset_s = e.time_offset_s;
        res
    }

    /// `parent_from_child` as a pose; `None` when the quaternion is not finite or is zero.
    pub fn parent_from_child(&self) -> Option<Pose> {
        let [x, y, z, w] = self.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !n.is_finite() || n < 1e-6 || self.translation_m.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let [tx, ty, tz] = self.translation_m;
        Some(Pose::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    /// The covariance as a matrix.
    pub fn covariance_matrix(&self) -> Mat6 {
        Mat6::from_fn(|r, c| self.covariance[r][c])
    }

    /// Set the covariance from a matrix (and the extrinsic's block of `covariance_with_time`).
    pub fn set_covariance(&mut self, cov: &Mat6) {
        for r in 0..6 {
            for c in 0..6 {
                self.covariance[r][c] = cov[(r, c)];
                self.covariance_with_time[r][c] = cov[(r, c)];
            }
        }
    }

    /// Set the pose and, from `covariance` (x y z rx ry rz dt, right perturbation), the
    /// covariances (the parent's axes' `covariance_ros` with them) and the clock offset.
    pub fn set_estimate(
        &mut self,
        parent_from_child: &Pose,
        offset_s: f64,
        covariance: &crate::Mat7,
    ) {
        let fresh = Self::new(&self.parent_frame, &self.child_frame, parent_from_child, "");
        self.translation_m = fresh.translation_m;
        self.rotation_xyzw = fresh.rotation_xyzw;
        self.rotation_rpy_deg = fresh.rotation_rpy_deg;
        let cov = Mat6::from_fn(|r, c| covariance[(r, c)]);
        self.set_covariance(&cov);
        let e = crate::Extrinsic {
            frames: crate::FramePair::new(&self.parent_frame, &self.child_frame),
            parent_from_child: *parent_from_child,
            covariance: cov,
            time_offset_s: offset_s,
        };
        let ros = e.covariance_in_parent();
        for r in 0..6 {
            for c in 0..6 {
                self.covariance_ros[r][c] = ros[(r, c)];
            }
        }
        let cross = crate::Vec6::from_fn(|r, _| covariance[(r, 6)]);
        self.set_time_offset(offset_s, covariance[(6, 6)], &cross);
    }

    /// Set the clock offset, its variance and its covariance with the extrinsic.
    pub fn set_time_offset(&mut self, offset_s: f64, variance_s2: f64, cross: &crate::Vec6) {
        self.time_offset_s = offset_s;
        self.time_offset_std_s = variance_s2.max(0.0).sqrt();
        for r in 0..6 {
            self.covariance_with_time[r][6] = cross[r];
            self.covariance_with_time[6][r] = cross[r];
        }
        self.covariance_with_time[6][6] = variance_s2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{se3, Vec6};

    #[test]
    fn serde_round_trip_uses_final_key() {
        let pose = se3::exp(&Vec6::new(0.1, 0.2, 0.3, 0.01, 0.02, 0.03));
        let res = CalibrationResult::new("lidar_a", "lidar_b", &pose, "mle");
        let text = serde_json::to_string(&res).unwrap();
        assert!(text.contains("\"final\""));
        let back: CalibrationResult = serde_json::from_str(&text).unwrap();
        let p = back.parent_from_child().unwrap();
        assert!((p.translation.vector - pose.translation.vector).norm() < 1e-15);
        assert!(p.rotation.angle_to(&pose.rotation) < 1e-12);
    }
}
