//! From an information matrix to a covariance, with one answer for the directions it does
//! not determine.

use crate::Mat6;

/// Variance stated for a direction nothing determines [m^2 or rad^2]: a standard deviation of
/// 10 m or 10 rad, beyond any lever arm or angle, so a reader takes it as "unknown"; a marker,
/// not an estimate. Every stage uses this one value.
pub const UNKNOWN_VARIANCE: f64 = 1e2;

/// `H^-1`, or [`UNKNOWN_VARIANCE`] on every direction when `H` is singular.
pub fn covariance_from_information(h: &Mat6) -> Mat6 {
    h.try_inverse()
        .unwrap_or_else(|| Mat6::identity() * UNKNOWN_VARIANCE)
}
