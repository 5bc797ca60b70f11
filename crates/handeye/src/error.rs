//! Errors of the hand-eye stage. Each variant says when it occurs and what the caller can do.

/// Why the hand-eye problem could not be solved.
#[derive(Debug, thiserror::Error)]
pub enum HandEyeError {
    /// Fewer pairs rotate enough to be informative than the problem needs. Record more
    /// motion with rotation about at least two different axes, or lower
    /// `min_rotation_deg` if the rotations are small but well measured.
    #[error(
        "only {informative} of {total} motion pairs rotate by at least {min_rotation_deg} deg \
         ({rejected_by_covariance} more were rejected for their covariance); at least {needed} are \
         needed: without rotation the extrinsic cannot be determined from motion"
    )]
    TooFewInformativePairs {
        /// Pairs that rotate enough.
        informative: usize,
        /// All pairs given.
        total: usize,
        /// Rejected by the covariance test.
        rejected_by_covariance: usize,
        /// The minimum.
        needed: usize,
        /// The rotation threshold used [deg].
        min_rotation_deg: f64,
    },
    /// A closed-form solver found the motion degenerate for its method.
    #[error("the {method} closed form failed: {source}")]
    ClosedForm {
        /// Method name.
        method: &'static str,
        /// The cause.
        #[source]
        source: crate::closed_form::ClosedFormError,
    },
    /// Sample consensus found no hypothesis consistent with enough pairs: the motions of A and
    /// B disagree (wrong topics, wrong time association, or more than half outliers).
    #[error("sample consensus found no extrinsic consistent with the motion pairs: {0}")]
    NoConsensus(String),
    /// Every direction of the extrinsic is unobservable.
    #[error("the motion determines no part of the extrinsic: {0}")]
    NothingObservable(String),
}
