//! Motion pairs: the relative motions of two rigidly joined sensors over the same interval.
//!
//! For one interval, `a_motion = a0_from_a1` is how sensor `a` moved and `b_motion = b0_from_b1`
//! how `b` moved. With the extrinsic `X = a_from_b`, `a0_from_b1 = A X = X B`, so
//! `A_i X = X B_i`: the hand-eye equation.

use crate::{Mat6, Pose, Vec6};

/// One interval seen by both sensors.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionPair {
    /// Start of the interval on sensor a's clock [s].
    pub t0_s: f64,
    /// End of the interval on sensor a's clock [s].
    pub t1_s: f64,
    /// `a0_from_a1`.
    pub a_motion: Pose,
    /// `b0_from_b1`.
    pub b_motion: Pose,
    /// Covariance of a right perturbation of `a_motion` (order x y z rx ry rz), if known.
    pub a_covariance: Option<Mat6>,
    /// Covariance of a right perturbation of `b_motion`, if known.
    pub b_covariance: Option<Mat6>,
    /// When `a_covariance` is map-anchored (the jitter of the two end poses), the covariance
    /// of the steps compounded over the motion: the shape of the random walk of the odometry's
    /// slowly drifting map, whose size the hand-eye estimates (a variance component).
    pub a_drift_covariance: Option<Mat6>,
    /// The same for `b_motion`.
    pub b_drift_covariance: Option<Mat6>,
    /// How `b_motion` changes with b's clock offset `d` (see `lidarcal_sync`'s convention: b's
    /// stamp `t` was taken at `t - d` on a's clock), as a right-perturbation rate per second:
    /// `B(d + e) = B(d) Exp(b_rate e)` to first order. It is b's body velocity at the pair's end
    /// minus that at its start carried through B: zero when b moves at constant velocity,
    /// which is why such motion cannot tell the offset. `None` when not computed.
    pub b_rate: Option<Vec6>,
    /// How noisy `b_rate` is: its covariance per unit of the covariance of one of b's motions
    /// [1/s^2]. The rate is a difference of velocities, each a motion over a short span
    /// divided by the span, so its noise is b's motion noise times `1/span0^2 + 1/span1^2`.
    /// Without it, pose noise alone would pass for information about the clock offset.
    pub b_rate_noise_gain: Option<f64>,
}

/// A sequence of consecutive motion pairs.
pub type MotionPairs = Vec<MotionPair>;

impl MotionPair {
    /// Rotation angles of the two motions [rad].
    pub fn rotation_angles_rad(&self) -> (f64, f64) {
        (
            self.a_motion.rotation.angle(),
            self.b_motion.rotation.angle(),
        )
    }
}
