//! The odometry's parameters, their defaults (written here once) and their checks.

use lidarcal_core::params::{check_fields, field, positive, Field, ParamError};
use serde::{Deserialize, Serialize};

/// The odometry's section of the config tree.
pub const SECTION: &str = "odometry";

/// Parameters of [`crate::Odometry`] and [`crate::run_sequence`], defaults for a 64-beam
/// automotive lidar. In a config file (TOML) every field is optional and unknown keys are
/// errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryParams {
    /// Points beyond this are dropped, and map voxels beyond it pruned [m].
    pub max_range_m: f64,
    /// Points nearer than this (the vehicle itself) are dropped [m].
    pub min_range_m: f64,
    /// Map voxel size [m].
    pub map_voxel_m: f64,
    /// Scan downsampling voxel for registration [m].
    pub scan_voxel_m: f64,
    /// Neighbours (kd-tree) for the scan's point covariances; 0 uses the 3x3x3 block of
    /// scan voxels instead (27 hash lookups: about 3x faster, slightly noisier).
    pub k_neighbors: usize,
    /// When positive, the scan's point covariances come from every point in the 3x3x3 block
    /// of cells of this size around each instead ([`lidarcal_registration::covariances::estimate_cell_moments`]) [m];
    /// 0: as `k_neighbors` says.
    pub covariance_cell_m: f64,
    /// Points per map voxel.
    pub max_points_per_voxel: u32,
    /// A full map voxel still takes the points of a view from nearer than this fraction of
    /// the mean range its points were seen from; 0: a full voxel takes nothing (KISS-ICP's
    /// rule). See the odometry crate's `gaussian_map`.
    pub closer_view_fraction: f64,
    /// KISS-ICP's initial threshold [m].
    pub initial_threshold_m: f64,
    /// KISS-ICP's minimum motion for a threshold update [m].
    pub min_motion_m: f64,
    /// Deskew when points carry time.
    pub deskew: bool,
    /// Passes over a whole sequence when deskewing (for a pipeline that has all scans, such as
    /// `lidarcal odometry`; one [`crate::Odometry`] is always one pass): 2 runs the odometry again,
    /// each sweep deskewed with the first pass's velocity around it
    /// ([`crate::velocity::body_velocities`]); 1 is online, KISS-ICP-like.
    pub deskew_passes: usize,
    /// Registration iteration limit.
    pub max_iterations: usize,
    /// Multiplier of the voxel-clustered motion covariance for what it still misses (errors
    /// shared across voxels: a wall's reconstruction in the map, the map's own pose error, the
    /// deskewing). 6.0, with `covariance_floor_deg` = 0.02, is calibrated on the per-step
    /// errors of the simulated tunnel against its truth (`bench/odometry_nees.py`, seeds 1-20,
    /// both VLP-16s, 1 m / 0.6 m voxels: mean NEES 4.04 / 3.82 = 0.67x / 0.64x of 6, 0.80% /
    /// 0.38% of the steps beyond the chi-square(6) 99.9% quantile; held-out seeds 21-40: 3.97
    /// / 3.99, 0.48% / 0.75%). The errors have heavier tails than a Gaussian, so a scale that
    /// brought the mean to 6 would leave 2-3% of the steps beyond that quantile. (6.75 before
    /// the weak directions' dead reckoning, which states the held directions' errors, and
    /// with it the mean fell to 3.47 / 3.39.) Fitted to a narrow scene with finer voxels, it
    /// rises (see [`crate::scene`]). On the synthetic hall of tests/synthetic_nees.rs (2 cm
    /// noise, no motion distortion) the mean is 6.4 (5.7 at 6.75; 9.9 without the floor).
    pub covariance_inflation: f64,
    /// Standard deviation added to every rotation axis of a motion's covariance, after the
    /// inflation [deg]: no rotation of a step is stated as better known than this. On the
    /// simulated tunnel the clustered covariance's best-known direction (a rotation, at about
    /// 0.02 deg) is the one its errors overrun: it carried 44% of the NEES of the steps beyond
    /// the chi-square(6) 99.9% quantile against 22% over all steps (`bench/odometry_nees.py`,
    /// seeds 1-20). Calibrated with `covariance_inflation` there, see its note.
    pub covariance_floor_deg: f64,
    /// A scan whose match is doubtful by more than this rotation (the standard deviation that
    /// rival matches and an unfinished iteration add to its covariance) [deg] is not added to
    /// the map, nor to the deskewing velocity: its pose and covariance are still reported, but
    /// a wrong pose does not corrupt the map the next scans register to. 0 adds every scan.
    pub doubtful_match_deg: f64,
    /// Largest standard deviation of the change of a scan's motion from the last one's, per
    /// translation axis [m] (the constant-velocity prediction's error beyond the last motion's
    /// own, estimated from the recent scans, starts here). A direction in which a match is
    /// less certain than the prediction (a tunnel along its axis, a round tunnel about it) is
    /// held to the prediction and reported with about its uncertainty (see `odometry::weak`).
    /// 0 (with `prediction_sigma_deg`) never holds.
    pub prediction_sigma_m: f64,
    /// The same per rotation axis [deg].
    pub prediction_sigma_deg: f64,
    /// Voxel size of the coarse map (3-4 map voxels) used first, for a wide basin (jerky hand-held motion);
    /// 0 disables the coarse stage [m].
    pub coarse_voxel_m: f64,
    /// Register the first motion again by GICP between the first two sweeps' points at a
    /// tenth of the map voxel (see the odometry's `startup` module), for dense lidars. Off by
    /// default: it brings the small_gicp pair to 2 mm / 0.013 deg of its reference (the voxel
    /// map: 2.5 cm / 0.30 deg), but on the simulated VLP-16s in motion it put the first motion
    /// 0.65-1.2 deg off the truth (the voxel map: 0.1-0.6 deg).
    pub startup_refine: bool,
    /// Fit the lengths the config does not give (voxels, near-range cut, first threshold)
    /// and with them the covariance floor and inflation to the scene, from the scans' median
    /// range: finer in a narrow drift or a small room, the defaults in open scenes (see
    /// [`crate::scene`]; done by a pipeline that has the scans, not by [`crate::Odometry`]).
    pub fit_to_scene: bool,
    /// The fitted parameters the config file gave (set by its reader, not itself a key): the
    /// fit keeps them.
    #[serde(skip)]
    pub given: Vec<Fitted>,
    /// How to run, not what to compute (not in the config file): whether a scan's
    /// correspondences are summed on the rayon pool. Off when lidars run side by side, one
    /// thread each or more per core: the splitting then only adds waits (13% of the wall time
    /// of two VLP-16s on 2 cores). The sums are the same to the bit either way.
    #[serde(skip, default = "parallel_by_default")]
    pub parallel: bool,
}

fn parallel_by_default() -> bool {
    true
}

impl Default for OdometryParams {
    fn default() -> Self {
        Self {
            max_range_m: 100.0,
            min_range_m: 2.0,
            map_voxel_m: 1.0,
            scan_voxel_m: 0.6,
            k_neighbors: 0,
            covariance_cell_m: 0.0,
            max_points_per_voxel: 20,
            closer_view_fraction: 0.0,
            initial_threshold_m: 2.0,
            min_motion_m: 0.1,
            deskew: true,
            deskew_passes: 2,
            max_iterations: 30,
            covariance_inflation: 6.0,
            covariance_floor_deg: 0.02,
            doubtful_match_deg: 0.6,
            coarse_voxel_m: 3.0,
            startup_refine: false,
            fit_to_scene: true,
            given: Vec::new(),
            parallel: true,
            prediction_sigma_m: 0.05,
            prediction_sigma_deg: 1.0,
        }
    }
}

/// Why odometry parameters were refused.
pub type ParamsError = ParamError;

/// `Some(v)` when `v` is not 0 (0 turns the feature off, and is outside no bound).
fn unless_off(v: f64) -> Option<f64> {
    (v != 0.0).then_some(v)
}

/// Every number's range: wide enough for any lidar and scene (the scene fit's finest voxels
/// are a quarter of the defaults), narrow enough that no value makes a run crawl (a voxel of
/// a centimetre keeps every point; a thousand iterations per scan).
pub const BOUNDS: &[Field<OdometryParams>] = &[
    field("max_range_m", 1.0, 1000.0, |p| Some(p.max_range_m)),
    field("min_range_m", 0.0, 100.0, |p| Some(p.min_range_m)),
    field("map_voxel_m", 0.05, 20.0, |p| Some(p.map_voxel_m)),
    field("scan_voxel_m", 0.05, 20.0, |p| Some(p.scan_voxel_m)),
    field("k_neighbors", 0.0, 64.0, |p| Some(p.k_neighbors as f64)),
    field("covariance_cell_m", 0.05, 20.0, |p| {
        unless_off(p.covariance_cell_m)
    }),
    field("max_points_per_voxel", 1.0, 100.0, |p| {
        Some(f64::from(p.max_points_per_voxel))
    }),
    field("closer_view_fraction", 0.0, 0.99, |p| {
        Some(p.closer_view_fraction)
    }),
    field("initial_threshold_m", 0.01, 50.0, |p| {
        Some(p.initial_threshold_m)
    }),
    field("min_motion_m", 0.0, 10.0, |p| Some(p.min_motion_m)),
    field("deskew_passes", 1.0, 2.0, |p| Some(p.deskew_passes as f64)),
    field("max_iterations", 1.0, 100.0, |p| {
        Some(p.max_iterations as f64)
    }),
    field("covariance_inflation", 0.01, 1000.0, |p| {
        Some(p.covariance_inflation)
    }),
    field("covariance_floor_deg", 0.0, 10.0, |p| {
        Some(p.covariance_floor_deg)
    }),
    field("doubtful_match_deg", 0.0, 180.0, |p| {
        Some(p.doubtful_match_deg)
    }),
    field("prediction_sigma_m", 0.0, 10.0, |p| {
        Some(p.prediction_sigma_m)
    }),
    field("prediction_sigma_deg", 0.0, 180.0, |p| {
        Some(p.prediction_sigma_deg)
    }),
    field("coarse_voxel_m", 0.1, 50.0, |p| {
        unless_off(p.coarse_voxel_m)
    }),
];

impl OdometryParams {
    /// Check every value; the error names the parameter (`odometry.map_voxel_m`).
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [
            ("max_range_m", self.max_range_m),
            ("map_voxel_m", self.map_voxel_m),
            ("scan_voxel_m", self.scan_voxel_m),
            ("initial_threshold_m", self.initial_threshold_m),
            ("covariance_inflation", self.covariance_inflation),
        ] {
            positive(SECTION, name, v)?;
        }
        if !(self.min_range_m >= 0.0 && self.min_range_m < self.max_range_m) {
            return Err(ParamError::new(
                SECTION,
                "min_range_m",
                format!("must be in [0, max_range_m), got {}", self.min_range_m),
            ));
        }
        if !(self.covariance_cell_m >= 0.0 && self.covariance_cell_m.is_finite()) {
            return Err(ParamError::new(
                SECTION,
                "covariance_cell_m",
                format!(
                    "must be 0 (off) or a positive number of metres, got {}",
                    self.covariance_cell_m
                ),
            ));
        }
        if !(self.min_motion_m >= 0.0 && self.min_motion_m.is_finite()) {
            return Err(ParamError::new(
                SECTION,
                "min_motion_m",
                format!("must be a non-negative number, got {}", self.min_motion_m),
            ));
        }
        if !(self.doubtful_match_deg >= 0.0 && self.doubtful_match_deg.is_finite()) {
            return Err(ParamError::new(
                SECTION,
                "doubtful_match_deg",
                format!(
                    "must be 0 (off) or a positive number of degrees, got {}",
                    self.doubtful_match_deg
                ),
            ));
        }
        for (name, v) in [
            ("prediction_sigma_m", self.prediction_sigma_m),
            ("prediction_sigma_deg", self.prediction_sigma_deg),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(ParamError::new(
                    SECTION,
                    name,
                    format!("must be 0 (never hold) or a positive number, got {v}"),
                ));
            }
        }
        if (self.prediction_sigma_m > 0.0) != (self.prediction_sigma_deg > 0.0) {
            return Err(ParamError::new(
                SECTION,
                "prediction_sigma_m",
                "prediction_sigma_m and prediction_sigma_deg are both 0 (never hold) or both positive",
            ));
        }
        if !(self.covariance_floor_deg >= 0.0 && self.covariance_floor_deg.is_finite()) {
            return Err(ParamError::new(
                SECTION,
                "covariance_floor_deg",
                format!(
                    "must be 0 (no floor) or a positive number of degrees, got {}",
                    self.covariance_floor_deg
                ),
            ));
        }
        if !(0.0..1.0).contains(&self.closer_view_fraction) {
            return Err(ParamError::new(
                SECTION,
                "closer_view_fraction",
                format!(
                    "must be 0 (a full voxel takes nothing) or a fraction below 1, got {}",
                    self.closer_view_fraction
                ),
            ));
        }
        if !(self.coarse_voxel_m >= 0.0 && self.coarse_voxel_m.is_finite()) {
            return Err(ParamError::new(
                SECTION,
                "coarse_voxel_m",
                format!(
                    "must be 0 (no coarse stage) or a positive size, got {}",
                    self.coarse_voxel_m
                ),
            ));
        }
        if !(1..=2).contains(&self.deskew_passes) {
            return Err(ParamError::new(
                SECTION,
                "deskew_passes",
                format!("must be 1 or 2, got {}", self.deskew_passes),
            ));
        }
        for (name, v) in [
            ("max_points_per_voxel", self.max_points_per_voxel as usize),
            ("max_iterations", self.max_iterations),
        ] {
            if v == 0 {
                return Err(ParamError::new(SECTION, name, "must be at least 1"));
            }
        }
        check_fields(SECTION, BOUNDS, self)
    }
}

/// A parameter the scene fit sets, unless the config gives it: the lengths that scale with
/// the space ([`Fitted::LENGTHS`]), and the rotation floor and inflation that the map voxel
/// calls for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fitted {
    /// `map_voxel_m`.
    MapVoxel,
    /// `scan_voxel_m`.
    ScanVoxel,
    /// `coarse_voxel_m`.
    CoarseVoxel,
    /// `min_range_m`.
    MinRange,
    /// `initial_threshold_m`.
    InitialThreshold,
    /// `covariance_floor_deg`.
    CovarianceFloor,
    /// `covariance_inflation`.
    CovarianceInflation,
}

impl Fitted {
    /// Every fitted parameter.
    pub const ALL: [Fitted; 7] = [
        Fitted::MapVoxel,
        Fitted::ScanVoxel,
        Fitted::CoarseVoxel,
        Fitted::MinRange,
        Fitted::InitialThreshold,
        Fitted::CovarianceFloor,
        Fitted::CovarianceInflation,
    ];

    /// The lengths that scale with the space.
    pub const LENGTHS: [Fitted; 5] = [
        Fitted::MapVoxel,
        Fitted::ScanVoxel,
        Fitted::CoarseVoxel,
        Fitted::MinRange,
        Fitted::InitialThreshold,
    ];

    /// Its key in the config's `[odometry]` section (the one place a name stands for it; a
    /// test checks each is a field of [`OdometryParams`]).
    pub fn key(self) -> &'static str {
        match self {
            Fitted::MapVoxel => "map_voxel_m",
            Fitted::ScanVoxel => "scan_voxel_m",
            Fitted::CoarseVoxel => "coarse_voxel_m",
            Fitted::MinRange => "min_range_m",
            Fitted::InitialThreshold => "initial_threshold_m",
            Fitted::CovarianceFloor => "covariance_floor_deg",
            Fitted::CovarianceInflation => "covariance_inflation",
        }
    }

    /// The fitted parameters among a config section's keys.
    pub fn among<'a>(keys: impl IntoIterator<Item = &'a String>) -> Vec<Fitted> {
        let keys: Vec<&String> = keys.into_iter().collect();
        Fitted::ALL
            .into_iter()
            .filter(|f| keys.iter().any(|k| k.as_str() == f.key()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_a_partial_file_keeps_the_rest() {
        OdometryParams::default().validate().unwrap();
        let p: OdometryParams = toml::from_str("map_voxel_m = 0.5\n").unwrap();
        assert_eq!(p.map_voxel_m, 0.5);
        assert_eq!(p.scan_voxel_m, OdometryParams::default().scan_voxel_m);
        assert!(toml::from_str::<OdometryParams>("voxel = 1.0\n").is_err());
    }

    #[test]
    fn out_of_range_values_name_the_parameter() {
        let bad = |p: OdometryParams| p.validate().unwrap_err().to_string();
        let d = OdometryParams::default();
        assert!(bad(OdometryParams {
            scan_voxel_m: -1.0,
            ..d.clone()
        })
        .starts_with("odometry.scan_voxel_m: must be a positive number"));
        assert!(bad(OdometryParams {
            deskew_passes: 3,
            ..d.clone()
        })
        .contains("deskew_passes: must be 1 or 2"));
        assert!(bad(OdometryParams {
            min_range_m: 200.0,
            ..d.clone()
        })
        .contains("min_range_m"));
        assert!(bad(OdometryParams {
            covariance_floor_deg: f64::NAN,
            ..d.clone()
        })
        .contains("covariance_floor_deg"));
        assert!(bad(OdometryParams {
            max_iterations: 0,
            ..d
        })
        .contains("max_iterations: must be at least 1"));
    }
}
