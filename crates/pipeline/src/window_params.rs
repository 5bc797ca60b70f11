//! The `[window]` section: the extrinsic over sliding windows of the recording, and the test
//! for a change of the mount.

use lidarcal_core::params::{check_fields, field, Field, ParamError};
use lidarcal_sync::AutoSeconds;
use serde::{Deserialize, Serialize};

/// How the mount is followed over time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowParams {
    /// Estimate each lidar's extrinsic and clock offset over sliding windows and test whether
    /// the mount changed during the recording (on by default: a whole-run estimate over a
    /// mount that moved is a blend of two mounts, stated with a small covariance).
    pub enabled: bool,
    /// Each window's length [s], or `auto`: the shortest whose motion and keyframes determine
    /// every component the whole recording determines (within [`WindowParams::MAX_STD_DEG`]
    /// and [`WindowParams::MAX_STD_M`]).
    pub length_s: AutoSeconds,
    /// Windows start this far apart [s], or `auto`: a quarter of the length.
    pub step_s: AutoSeconds,
    /// The change test's probability of reporting a change where the mount stayed put, over
    /// the whole recording: the look-elsewhere effect of testing every split time is in it.
    pub false_alarm: f64,
}

impl Default for WindowParams {
    fn default() -> Self {
        Self {
            enabled: true,
            length_s: AutoSeconds::Auto,
            step_s: AutoSeconds::Auto,
            false_alarm: 1e-3,
        }
    }
}

impl WindowParams {
    /// The section's name in the config tree.
    pub const SECTION: &'static str = "window";

    /// A window determines a rotation when its standard deviation is at most this [deg] ...
    pub const MAX_STD_DEG: f64 = 0.1;
    /// ... and a translation at most this [m] (or, for a rig whose whole recording says less,
    /// three times the whole's, scaled to the window's length).
    pub const MAX_STD_M: f64 = 0.01;

    /// Every number's range.
    pub const BOUNDS: &'static [Field<Self>] = &[
        field("length_s", 1.0, 3600.0, |p| p.length_s.seconds()),
        field("step_s", 0.1, 3600.0, |p| p.step_s.seconds()),
        field("false_alarm", 1e-6, 0.2, |p| Some(p.false_alarm)),
    ];

    /// Check every value; the error names the parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_fields(Self::SECTION, Self::BOUNDS, self)
    }
}
