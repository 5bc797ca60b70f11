//! Start-up: the first motions registered again against the points of the scans before them.
//!
//! A Gaussian voxel map of one or two sweeps is a poor model of the surfaces: each voxel holds
//! a few rings of one sweep, and its Gaussian is the shape of those rings as much as of the
//! surface. On the small_gicp pair (two real frames) the scan-to-voxel-map cost has its
//! minimum 0.15-0.42 deg (mostly roll) from the reference at every voxel size from 0.1 to 1 m,
//! and the scan voxel's centroids (0.3-0.6 m) move point GICP by as much, while GICP between
//! the points themselves at 0.1 m reaches the reference to 0.1 mm. So while the map is young,
//! each match is refined by GICP on a kd-tree (the registration crate) between the scan's
//! points at a fine resolution and those of the scans before it, started from the voxel map's
//! match. The few scans it takes cost nothing over a recording; once the map holds
//! [`STARTUP_SCANS`] scans, their points are dropped and the voxel map alone carries on.
//!
//! Off by default ([`OdometryParams::startup_refine`]), because the point GICP it trusts is
//! itself biased on a sparse lidar: on the simulated VLP-16s in motion (legged or hand-held,
//! seeds 1-4, with or without motion distortion and deskewing) it put the first motion
//! 0.65-1.2 deg and 2-5 cm off the truth where the voxel map erred 0.15-0.5 deg, the same way
//! on every seed (wheeled at 1 m/s and still sweeps: better than the voxel map). Registered
//! from the truth itself, two undistorted simulated VLP-16 sweeps at 0.1 m move 0.59 / 0.54
//! deg (roll / pitch) and 2 cm away (point-to-plane and point-to-point alike; at 0.3 m: 0.03
//! deg): at that resolution the points are samples of 16 rings that slide over the surfaces as
//! the lidar moves, and the match aligns the rings. The small_gicp pair's reference is the
//! same method at the same resolution on a denser lidar, so agreeing with it shows
//! consistency, not truth. (Dropping the neighbourhoods that are lines, one ring, did not help
//! the simulated sweeps and moved the pair 0.57 deg.)
//!
//! The pair is a Velodyne HDL-32E (32 rings 1.33 deg apart). On a simulated HDL-32E
//! (`bench/first_motion.py`, seeds 1-2, the first motion against the exact truth) the stage
//! is as biased as on the VLP-16: legged in the tunnel 0.30-0.63 deg (the voxel map
//! 0.05-0.11), legged in the hall 0.48-0.50 deg (the voxel map 0.00); only on a 64-ring
//! OS1-64 does it help (legged and hand-held in the tunnel: 0.02-0.08 deg and 0.1-0.4 cm,
//! the voxel map 0.03-0.29 deg and 1.5-2.9 cm). So it stays off for every lidar.
//!
//! Not the tilted discs of one ring (the map refinement's bias, cured there by wide cells):
//! with the fine points' covariances from the moments of 0.3 or 0.5 m cells instead of 10
//! neighbours (seeds 1-2, legged and hand-held) the stage still put the simulated
//! VLP-16's first motion 0.13-1.08 deg off (0.5 m: 0.17-0.87 on the legged runs) and the
//! HDL-32E's 0.05-0.56, and moved the small_gicp pair away from its reference (0.5 m:
//! 0.47 cm / 0.054 deg; 0.8 m: 0.77 cm / 0.197 deg).

use super::{Odometry, OdometryParams};
use crate::vgicp::MapMatch;
use lidarcal_core::{Pose, Vec3};
use lidarcal_registration::{register, Factor, Kernel, PreparedCloud, RegistrationParams};

/// Scans whose fine points form the start-up target; the motions of the scans after each of
/// them, up to this many, are refined against it. One: the first motion, whose map is a
/// single sweep. Three cost 3-7x the odometry of a 10-scan recording (HDL-64E, BALM) and
/// made BALM's second frame worse (6.9 cm from small_gicp, was 1.5): a target of two or three
/// sweeps carries the voxel map's pose errors into its points' neighbourhoods.
pub(crate) const STARTUP_SCANS: usize = 1;

/// The fine resolution, as a fraction of the map voxel (0.1 m for the 1 m default, 5 cm for
/// a tunnel's 0.5 m).
const STARTUP_VOXEL_FRACTION: f64 = 0.1;

/// Neighbours of a fine point's covariance (small_gicp's default).
const STARTUP_NEIGHBOURS: usize = 10;

/// The target keeps every `STARTUP_TARGET_STRIDE`-th fine point and the scan every
/// `STARTUP_SOURCE_STRIDE`-th, each with its covariance from all the fine points around it
/// (the covariances' resolution is what matters: centroids of 0.3 m voxels with their own
/// covariances err by 0.3-0.5 deg). On the small_gicp pair through `lidarcal odometry`: 2.0 mm
/// / 0.013 deg from the reference; the scan's every 8th point 5.8 mm / 0.034 deg; the target's
/// every point with the scan's every 4th 2.1 mm / 0.016 deg (and GICP on every fine point of
/// both, in the registration crate, 0.1 mm / 0.001 deg at about six times the cost).
const STARTUP_TARGET_STRIDE: usize = 2;
/// See [`STARTUP_TARGET_STRIDE`].
const STARTUP_SOURCE_STRIDE: usize = 4;

/// The refinement is taken when it converged on at least this fraction of the scan's fine
/// points (fewer: the scan sees mostly what the first scans did not).
const STARTUP_MATCH_FRACTION: f64 = 0.5;

/// The refinement is taken when it moved the voxel map's match by less than this fraction of a
/// map voxel and [`STARTUP_MAX_TURN_DEG`]: the voxel map's errors are a few centimetres and
/// tenths of a degree; farther, the fine registration left the basin.
const STARTUP_MAX_SHIFT_FRACTION: f64 = 0.3;
/// See [`STARTUP_MAX_SHIFT_FRACTION`] [deg].
const STARTUP_MAX_TURN_DEG: f64 = 2.0;

/// The refinement stops when its step is below 0.1 mm and 0.006 deg (a step's noise on the
/// small_gicp pair is 1 mm and 0.005-0.01 deg).
const STARTUP_STEP_TOL: f64 = 1e-4;

/// The fine resolution of `params` [m].
pub(crate) fn startup_voxel_m(params: &OdometryParams) -> f64 {
    params.map_voxel_m * STARTUP_VOXEL_FRACTION
}

/// The start-up target: the fine points (world frame) of the first scans that entered the map.
#[derive(Default)]
pub(crate) struct Startup {
    world_points: Vec<Vec3>,
    target: Option<PreparedCloud>,
    scans: usize,
    /// Start-up is over: the target is dropped and no scan needs fine points.
    done: bool,
}

impl Startup {
    /// A scan arriving now needs its fine points (for the target or to be refined).
    pub(crate) fn wants_points(&self) -> bool {
        !self.done
    }

    /// Add a scan that entered the map at `world_from_sensor`; after [`STARTUP_SCANS`] scans
    /// the target stays as it is for one more refinement, then start-up ends.
    pub(crate) fn add(&mut self, fine: &[Vec3], world_from_sensor: &Pose) {
        if self.done {
            return;
        }
        if self.scans >= STARTUP_SCANS {
            *self = Self {
                done: true,
                ..Default::default()
            };
            return;
        }
        self.scans += 1;
        if fine.is_empty() {
            return;
        }
        self.world_points.extend(
            fine.iter()
                .map(|p| (world_from_sensor * nalgebra::Point3::from(*p)).coords),
        );
        self.target = Some(PreparedCloud::thinned(
            &self.world_points,
            STARTUP_TARGET_STRIDE,
            STARTUP_NEIGHBOURS,
        ));
    }
}

impl Odometry {
    /// The match `m` refined against the start-up target, when there is one and the scan
    /// carries fine points (see the module doc); otherwise `m` as it is.
    pub(super) fn refine_at_startup(&self, fine: &[Vec3], mut m: MapMatch) -> MapMatch {
        let Some(target) = self.startup.target.as_ref() else {
            return m;
        };
        if fine.len() < super::MIN_POINTS || self.motion_only {
            return m;
        }
        let source = PreparedCloud::thinned(fine, STARTUP_SOURCE_STRIDE, STARTUP_NEIGHBOURS);
        let params = RegistrationParams {
            factor: Factor::Gicp,
            kernel: Kernel::None,
            max_correspondence_m: self.params.map_voxel_m,
            rotation_tol_rad: STARTUP_STEP_TOL,
            translation_tol_m: STARTUP_STEP_TOL,
            parallel: self.params.parallel,
            ..Default::default()
        };
        let Ok(r) = register(target, &source, &m.world_from_sensor, &params) else {
            return m;
        };
        let moved = m.world_from_sensor.inverse() * r.target_from_source;
        let taken = r.converged
            && r.inliers as f64 >= STARTUP_MATCH_FRACTION * source.points.len() as f64
            && moved.translation.vector.norm()
                < STARTUP_MAX_SHIFT_FRACTION * self.params.map_voxel_m
            && moved.rotation.angle() < STARTUP_MAX_TURN_DEG.to_radians();
        if taken {
            m.world_from_sensor = r.target_from_source;
        }
        m
    }
}
