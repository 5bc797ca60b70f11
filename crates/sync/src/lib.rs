//! Time association: pairs the poses of two trajectories in time and turns them into
//! consecutive motion pairs `(A_i, B_i)` with their covariances.
//!
//! Sensor a's clock is the reference. A stamp `t` of sensor b is mapped to a's clock as
//! `t - time_offset_s` (the `time_offset_s` of `result.json`). For every pose of a, b's pose
//! at the same instant is the SE(3) interpolation of the two b poses around it when they are
//! at most `max_gap_s` apart (b's own pose at an equal stamp), or, when nearest-stamp
//! matching is chosen, the nearest b pose within `max_dt_s`; otherwise that pose of a is
//! skipped (and counted).

pub mod associate;
pub mod covariance;
pub mod offset;
pub mod params;
pub mod xcorr;

pub use associate::{associate, thin, Association, SyncError};
pub use covariance::{motion_pairs, motion_pairs_spanning, CovarianceTable, StepErrors};
pub use offset::{
    angular_speed_offset, coarse_offset, correlation_curve, OffsetError, OffsetEstimate,
    OffsetSearch,
};
pub use params::{
    AssociationParams, AutoSeconds, Matching, PairInterval, PairParams, TimeParams, Tolerances,
};
