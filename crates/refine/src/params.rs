//! Parameters of the map-based refinement.

use lidarcal_core::params::{check_fields, field, positive, Field, ParamError};
use serde::{Deserialize, Serialize};

/// Parameters of [`crate::refine`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineParams {
    /// Refine the extrinsics against the reference's map when both lidars' scans are at hand.
    /// On by default: on the simulated 120 s runs (three lidars, seeds never tuned on) the
    /// occluded lidar's lever-arm-like translation error of 3-9 mm (the motion alone) falls
    /// to 0.4-2.4 mm, rotations to 0.02 deg, with 7-D NEES inside 3 sigma; in the simulated
    /// hall it determines the height planar motion cannot, and rotations 0.10-0.15 deg off
    /// (the motion alone) come to 0.02-0.05 deg. See the systematic floors below.
    pub enabled: bool,
    /// The motion that deskews a keyframe's scans is the reference's trajectory's over this
    /// span about the scan [s]; 0 (the default) for its neighbouring poses, as the odometry's
    /// second pass has it. `evaluate` deskews over 0.5 s, since an odometry's error from one
    /// pose to the next bends each scan through a velocity from neighbours; here 0.5 s made
    /// the simulated hall's two false mount changes stronger (1.62 -> 1.99, 1.24 -> 1.32 times
    /// the threshold), so it is opt-in (BENCHMARK.md, "Each scan deskewed with the motion over
    /// half a second").
    pub deskew_span_s: f64,
    /// One keyframe of the other lidar per this much of the recording [s].
    pub keyframe_interval_s: f64,
    /// At most this many keyframes (spread evenly over the recording). 50: on the 10-minute
    /// two-lidar run 100 took about 10 s on 2 cores (every stage after the odometry together
    /// must stay under 15 s), and with the systematic floors below the fused estimate hardly
    /// depends on the count (the keyframes' scatter over 50 is 0.4-0.7 mm, under the 1 mm
    /// floor).
    pub max_keyframes: usize,
    /// The reference's local map at a keyframe: its scans within this of the keyframe [s]
    /// (under half the keyframe interval: neighbouring keyframes' maps share few scans, so
    /// their errors are nearly independent, as the covariance assumes).
    pub window_s: f64,
    /// Beyond those within `window_s`, the reference's scans within this of the keyframe [s]
    /// whose view holds what the keyframe's lidar sees join its local map (chosen by place,
    /// see `map_extra_scans`): a lidar looking down at the floor ahead sees ground the
    /// reference passes a second or two later. 3 s: in the simulated hall (wheeled, 120 s,
    /// seed 4401, never tuned on) the downward lidar's keyframes registered 48 of 50 (10 with
    /// the window alone) and its height came within 0.2 mm; the span is kept short because the
    /// scans are placed at the odometry's poses, whose drift grows with it.
    pub map_span_s: f64,
    /// At most this many such scans (each must add 3% of the keyframe's points to the view;
    /// 0: the window's scans only).
    pub map_extra_scans: usize,
    /// Fewest keyframes that must register for a refined estimate.
    pub min_keyframes: usize,
    /// The registration's correspondence distance in its final stage [m] (the first stage
    /// uses twice it).
    pub max_correspondence_m: f64,
    /// The keyframe scans' downsampling voxel [m], finer than the odometry's: a centroid
    /// of points on a curved wall lies off the wall by about a sixth of the voxel's squared
    /// half-width over the radius, and two lidars' centroids lie off it differently.
    pub scan_voxel_m: f64,
    /// The reference's local map's voxel [m] (the same argument for its Gaussians' means).
    pub map_voxel_m: f64,
    /// Both lidars' point covariances (the surface discs GICP matches) come from every point
    /// in the 3x3x3 block of cells of this size around each [m], wider than the odometry's
    /// (the block of scan voxels). A narrow neighbourhood of a sparse spinning lidar's point
    /// holds one ring, a line whose second direction is the range noise along the rays, so
    /// its disc tilts toward the lidar: on a floor seen on one side (the simulated hall's
    /// occluded lidar_b) the matches then erred by +4.2 mm in height and -35 mdeg in tilt,
    /// the same on every keyframe and seed, with the true trajectories. With 0.8 m cells:
    /// 0.9 mm and 3.6 mdeg at most (seeds 601-603, lidar_b and lidar_c), at no extra cost
    /// (a kd-tree's 30 neighbours did as well at 3.3x the time).
    pub covariance_cell_m: f64,
    /// Standard deviation of a systematic error of the map match, per translation axis,
    /// added to the keyframes' scatter [m]: what no number of keyframes averages away. In
    /// the simulated hall the occluded lidar's map estimate once erred by 5 mm (one axis) and
    /// 0.045 deg (a tilt), the same on every seed (601-603), where the keyframes' scatter said
    /// 0.8 mm and 0.003 deg (7-D NEES 275-356). That bias was the point covariances' (see
    /// `covariance_cell_m`); with them from wider cells, the map's own estimate with the
    /// odometry's trajectories (76 extrinsics, seeds 421-430, 331-340, 521-530,
    /// 601-604, 611-614) errs by 0.4-0.7 mm rms per translation axis (at most 1.8 mm) and
    /// 1.4-9.4 mdeg rms per rotation axis (at most 24 mdeg), about a third of what the
    /// earlier floors of 1 mm and 0.02 deg stated, so the fusion kept the motion's biases
    /// (its yaw: z-score positive on 50 of 60 tunnel extrinsics, the map's on 35). The floors
    /// are those rms errors with a margin: 0.7 mm and 0.008 deg.
    pub systematic_translation_m: f64,
    /// The same for each rotation axis [deg]: 0.008 (see `systematic_translation_m`).
    pub systematic_rotation_deg: f64,
    /// The keyframes' errors taken as equicorrelated with this correlation: the mean of n
    /// keyframes then errs with covariance `rho S + (1 - rho) S / n`, `S` a single keyframe's
    /// match covariance, so `rho` times the keyframes' mean match covariance is added beside
    /// the scatter and the floors above. It has the match's shape where the floors are the
    /// same on every axis: on the simulated tunnel a single keyframe of the occluded VLP-16
    /// determines yaw 2-4x better than roll and pitch, and the map's estimate errs in that
    /// proportion (yaw 2.6 mdeg rms, pitch 13). 0: off, the default: at 0.25 with floors of
    /// 0.3 mm / 0.003 deg the simulated figure8-ramp's rotation errors fell on 16 of 20
    /// extrinsics (yaw 6.4 -> 4.1 mdeg rms), but in the simulated hall the occluded lidar's
    /// one-sided tilt bias (13 mdeg, the same sign on every seed) is 3x what it explains and
    /// its NEES rose to 21-30 (BENCHMARK.md, the map's floors).
    pub systematic_correlation: f64,
    /// The keyframes determine the clock offset as well, from how their measurements follow
    /// the reference's velocity (see `combine`); off: the offset stays the motion's.
    pub estimate_offset: bool,
    /// The same floor for the offset [ms].
    pub systematic_offset_ms: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            enabled: true,
            deskew_span_s: 0.0,
            keyframe_interval_s: 1.0,
            max_keyframes: 50,
            window_s: 0.5,
            map_span_s: 3.0,
            map_extra_scans: 6,
            min_keyframes: 10,
            max_correspondence_m: 0.15,
            scan_voxel_m: 0.1,
            map_voxel_m: 0.2,
            covariance_cell_m: 0.8,
            systematic_translation_m: 0.0007,
            systematic_rotation_deg: 0.008,
            systematic_correlation: 0.0,
            estimate_offset: true,
            systematic_offset_ms: 0.0,
        }
    }
}

/// Every number's range: no value makes the refinement crawl (it costs about keyframes x
/// the points a window of scans holds at the scan voxel).
pub const BOUNDS: &[Field<RefineParams>] = &[
    field("keyframe_interval_s", 0.01, 3600.0, |p| {
        Some(p.keyframe_interval_s)
    }),
    field("max_keyframes", 8.0, 400.0, |p| {
        Some(p.max_keyframes as f64)
    }),
    field("window_s", 0.01, 5.0, |p| Some(p.window_s)),
    field("deskew_span_s", 0.0, 5.0, |p| Some(p.deskew_span_s)),
    field("map_span_s", 0.0, 30.0, |p| Some(p.map_span_s)),
    field("map_extra_scans", 0.0, 50.0, |p| {
        Some(p.map_extra_scans as f64)
    }),
    field("min_keyframes", 8.0, 400.0, |p| {
        Some(p.min_keyframes as f64)
    }),
    field("max_correspondence_m", 0.001, 5.0, |p| {
        Some(p.max_correspondence_m)
    }),
    field("scan_voxel_m", 0.05, 5.0, |p| Some(p.scan_voxel_m)),
    field("map_voxel_m", 0.05, 5.0, |p| Some(p.map_voxel_m)),
    field("covariance_cell_m", 0.05, 10.0, |p| {
        Some(p.covariance_cell_m)
    }),
    field("systematic_translation_m", 0.0, 1.0, |p| {
        Some(p.systematic_translation_m)
    }),
    field("systematic_rotation_deg", 0.0, 10.0, |p| {
        Some(p.systematic_rotation_deg)
    }),
    field("systematic_correlation", 0.0, 1.0, |p| {
        Some(p.systematic_correlation)
    }),
    field("systematic_offset_ms", 0.0, 1000.0, |p| {
        Some(p.systematic_offset_ms)
    }),
];

impl RefineParams {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive(SECTION, "keyframe_interval_s", self.keyframe_interval_s)?;
        positive(SECTION, "window_s", self.window_s)?;
        positive(SECTION, "max_correspondence_m", self.max_correspondence_m)?;
        positive(SECTION, "scan_voxel_m", self.scan_voxel_m)?;
        positive(SECTION, "map_voxel_m", self.map_voxel_m)?;
        positive(SECTION, "covariance_cell_m", self.covariance_cell_m)?;
        lidarcal_core::params::non_negative(
            SECTION,
            "systematic_translation_m",
            self.systematic_translation_m,
        )?;
        lidarcal_core::params::non_negative(
            SECTION,
            "systematic_rotation_deg",
            self.systematic_rotation_deg,
        )?;
        lidarcal_core::params::non_negative(
            SECTION,
            "systematic_offset_ms",
            self.systematic_offset_ms,
        )?;
        if !(0.0..=1.0).contains(&self.systematic_correlation) {
            return Err(ParamError::new(
                SECTION,
                "systematic_correlation",
                format!(
                    "must be in [0, 1] (a correlation), got {}",
                    self.systematic_correlation
                ),
            ));
        }
        if self.min_keyframes < 8 {
            return Err(ParamError::new(
                SECTION,
                "min_keyframes",
                format!(
                    "must be at least 8 (seven unknowns and their spread), got {}",
                    self.min_keyframes
                ),
            ));
        }
        if self.max_keyframes < self.min_keyframes {
            return Err(ParamError::new(
                SECTION,
                "max_keyframes",
                format!(
                    "must be at least min_keyframes ({}), got {}",
                    self.min_keyframes, self.max_keyframes
                ),
            ));
        }
        check_fields(SECTION, BOUNDS, self)
    }
}

/// The section's name in the config tree.
const SECTION: &str = "refine";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_correlation_outside_zero_to_one_is_refused_by_name() {
        for bad in [-0.1, 1.5, f64::NAN] {
            let p = RefineParams {
                systematic_correlation: bad,
                ..RefineParams::default()
            };
            let e = p.validate().expect_err("refused").to_string();
            assert!(e.contains("systematic_correlation"), "{e}");
        }
        let p = RefineParams {
            systematic_correlation: 0.25,
            ..RefineParams::default()
        };
        assert!(p.validate().is_ok());
    }
}
