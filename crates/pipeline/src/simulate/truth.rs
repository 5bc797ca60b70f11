//! `truth.json`: every extrinsic of a simulated run (in the result.json schema, parent = the
//! first lidar) and every clock offset, with the config that made it.

use super::config::SimConfig;
use lidarcal_core::CalibrationResult;
use serde::Serialize;

#[derive(Serialize)]
pub(crate) struct TruthLidar {
    pub(crate) name: String,
    pub(crate) clock_offset_s: f64,
    /// How fast this lidar's clock gains on the first lidar's [ppm]: its offset from it at
    /// time `t` of the run is `extrinsic.time_offset_s + clock_rate_ppm * 1e-6 * t`.
    pub(crate) clock_rate_ppm: f64,
    /// This lidar's own clock jump [ms] at `clock_jump_at_s` of the run (as configured, not
    /// against the first lidar's): `extrinsic.time_offset_s` holds before it.
    pub(crate) clock_jump_ms: f64,
    pub(crate) clock_jump_at_s: f64,
    pub(crate) blocked_fraction: f64,
    pub(crate) trajectory: String,
    pub(crate) scans: String,
    pub(crate) extrinsic: CalibrationResult,
}

#[derive(Serialize)]
pub(crate) struct Truth {
    pub(crate) parent_frame: String,
    pub(crate) lidars: Vec<TruthLidar>,
    pub(crate) config: SimConfig,
}
