//! Parameters of the evaluation.

use lidarcal_core::params::{check_fields, field, Field, ParamError};
use lidarcal_octree::OccupancyParams;
use serde::{Deserialize, Serialize};

/// Parameters of `lidarcal evaluate` (the `[evaluate]` section of the config tree).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluateParams {
    /// At most this many local windows, spread evenly over the recording (each a sample
    /// of the bootstrap: more windows, a surer comparison).
    pub windows: usize,
    /// Each window holds every lidar's scans within this span about its centre [s],
    /// placed by the reference's odometry (short: its drift must not blur the window).
    pub window_s: f64,
    /// The motion that deskews each scan is the trajectory's over this span about the
    /// scan [s], 0 for its neighbouring poses. An odometry errs from one pose to the next
    /// (in the simulated hall by about 10 mm at 10 Hz), and the velocity from neighbours
    /// bends each scan by about that much over its sweep: the others' surfaces blur and the
    /// downward lidar's point-to-plane minimum was 7.3 mm along the travel off the truth
    /// (0.7 mm over 0.5 s, 1.0 mm placed by the true trajectory). Longer spans smooth real
    /// changes of the motion too.
    pub deskew_span_s: f64,
    /// The evaluated lidar's points are thinned to one per voxel of this size [m].
    pub voxel_m: f64,
    /// The other lidars' surfaces: their points thinned to one per voxel of this size [m]
    /// (finer than `voxel_m`: a plane fitted to them is the metric's yardstick).
    pub surface_voxel_m: f64,
    /// At most this many of the evaluated lidar's points per window (every n-th beyond).
    pub max_points: usize,
    /// The others' planes: their points' moments in cells of this size [m]; a point counts
    /// towards the point-to-plane distance when its cell holds such a plane (elsewhere: a
    /// part of the scene they did not see, or no plane).
    pub plane_cell_m: f64,
    /// The point-to-plane distance's robust RMS truncates each distance at this [m], so
    /// that a few points on an edge or on something moving do not decide it.
    pub truncation_m: f64,
    /// The neighbourhoods of CorAl, the map entropy and the plane variance: cells of this
    /// size [m].
    pub radius_m: f64,
    /// The free-space test's octree: the others' rays in each window (to their points
    /// thinned at `ray_voxel_m`) at this resolution, out to `max_range_m`. 0.1 m: at 5 cm
    /// a wall's cells are too sparsely hit for its surface to stay closed, and the rays that
    /// graze it carve it free.
    pub free_space: OccupancyParams,
    /// The others' points are thinned to one per voxel of this size before their rays are
    /// cast [m] (half the octree's cell: every surface cell still holds an end).
    pub ray_voxel_m: f64,
    /// The free-space test's octrees per window: each window's grid is shifted by its own
    /// fraction of a cell (a surface's place within its cell decides whether a move of a
    /// fraction of a cell crosses into free space: mid-cell never, on a face at once; over
    /// windows of different shifts the share slopes where one grid's would step), and with
    /// more than one the shares of that many shifts are averaged (each costs the rays again;
    /// 4 did no better than 1 on simulated tunnels, at twice the time).
    pub free_space_phases: usize,
    /// Of each other lidar's scans in a window, at most this many cast their rays (spread
    /// over the window; each scan's rays cost as much as the rest of its metrics together).
    pub ray_scans: usize,
    /// Rays longer than this are cut there (OctoMap's maximum range) [m].
    pub max_range_m: f64,
    /// Resamples of the windows in the bootstrap.
    pub bootstrap: usize,
    /// The merged map of the whole run (`map.bt`, `map.ply`): its octree's resolution [m].
    pub map_resolution_m: f64,
    /// One scan of each lidar per this much of the recording goes into the merged map [s].
    pub map_interval_s: f64,
    /// At most this many scans of each lidar in the merged map (spread over the run).
    pub map_max_scans: usize,
}

impl Default for EvaluateParams {
    fn default() -> Self {
        Self {
            windows: 20,
            window_s: 1.0,
            deskew_span_s: 0.5,
            voxel_m: 0.1,
            surface_voxel_m: 0.05,
            max_points: 3000,
            plane_cell_m: 0.2,
            truncation_m: 0.1,
            radius_m: 0.5,
            free_space: OccupancyParams {
                resolution_m: 0.1,
                ..OccupancyParams::default()
            },
            ray_voxel_m: 0.05,
            free_space_phases: 1,
            ray_scans: 4,
            max_range_m: 40.0,
            bootstrap: 400,
            map_resolution_m: 0.1,
            map_interval_s: 1.0,
            map_max_scans: 300,
        }
    }
}

/// Every bounded number: windows from 4 (a bootstrap needs a few) to 500; the rest within
/// what a lidar's scene makes sense of.
pub const FIELDS: &[Field<EvaluateParams>] = &[
    field("windows", 4.0, 500.0, |p| Some(p.windows as f64)),
    field("window_s", 0.05, 30.0, |p| Some(p.window_s)),
    field("deskew_span_s", 0.0, 5.0, |p| Some(p.deskew_span_s)),
    field("voxel_m", 0.01, 2.0, |p| Some(p.voxel_m)),
    field("surface_voxel_m", 0.01, 1.0, |p| Some(p.surface_voxel_m)),
    field("max_points", 100.0, 1e6, |p| Some(p.max_points as f64)),
    field("plane_cell_m", 0.02, 5.0, |p| Some(p.plane_cell_m)),
    field("truncation_m", 0.005, 5.0, |p| Some(p.truncation_m)),
    field("radius_m", 0.05, 5.0, |p| Some(p.radius_m)),
    field("max_range_m", 1.0, 1000.0, |p| Some(p.max_range_m)),
    field("ray_voxel_m", 0.001, 1.0, |p| Some(p.ray_voxel_m)),
    field("free_space_phases", 1.0, 16.0, |p| {
        Some(p.free_space_phases as f64)
    }),
    field("ray_scans", 1.0, 1000.0, |p| Some(p.ray_scans as f64)),
    field("bootstrap", 50.0, 1e5, |p| Some(p.bootstrap as f64)),
    field("map_resolution_m", 0.01, 5.0, |p| Some(p.map_resolution_m)),
    field("map_interval_s", 0.01, 3600.0, |p| Some(p.map_interval_s)),
    field("map_max_scans", 1.0, 1e5, |p| Some(p.map_max_scans as f64)),
];

impl EvaluateParams {
    /// Check every field against its bound, naming it by `evaluate.field`.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_fields(SECTION, FIELDS, self)?;
        self.free_space.validate(&format!("{SECTION}.free_space"))
    }
}

/// The section's name in the config tree.
const SECTION: &str = "evaluate";
