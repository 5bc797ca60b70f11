//! The odometry's parameters and their defaults.

/// Parameters of [`Odometry`], defaults for a 64-beam automotive lidar.
#[derive(Clone, Debug, PartialEq)]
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
    /// Points per map voxel.
    pub max_points_per_voxel: u32,
    /// KISS-ICP's initial threshold [m].
    pub initial_threshold_m: f64,
    /// KISS-ICP's minimum motion for a threshold update [m].
    pub min_motion_m: f64,
    /// Deskew when points carry time.
    pub deskew: bool,
    /// Passes over a whole sequence when deskewing (for a pipeline that has all scans, such as
    /// `lidarcal odometry`; one [`Odometry`] is always one pass): 2 runs the odometry again,
    /// each sweep deskewed with the first pass's velocity around it
    /// ([`crate::velocity::body_velocities`]); 1 is online, KISS-ICP-like.
    pub deskew_passes: usize,
    /// Registration iteration limit.
    pub max_iterations: usize,
    /// Multiplier of the voxel-clustered motion covariance for what it still misses (errors
    /// shared across voxels: a wall's reconstruction in the map, the map's own pose error);
    /// 10 is calibrated on synthetic scans with known noise (tests/synthetic_nees.rs: mean
    /// NEES 6.9; it was 7 until each point searched the voxels around it, which brought the
    /// NEES at 7 to 9.9; the unclustered Hessian needed 2.5, but it was also inflated by the
    /// robust kernel's down-weighting, which the sandwich does not double-count). On the
    /// demo's simulated tunnel the per-step NEES against the truth then has a median of 5.1
    /// (lidar_a) and 7.0 (the occluded lidar_b), where a chi-square with 6 degrees of freedom
    /// has 5.3; their means, 14 and 38, say that the errors have heavy tails.
    pub covariance_inflation: f64,
    /// A scan whose match is doubtful by more than this rotation (the standard deviation that
    /// rival matches and an unfinished iteration add to its covariance) [deg] is not added to
    /// the map, nor to the deskewing velocity: its pose and covariance are still reported, but
    /// a wrong pose does not corrupt the map the next scans register to. 0 adds every scan.
    pub doubtful_match_deg: f64,
    /// Voxel size of the coarse map (3-4 map voxels) used first, for a wide basin (jerky hand-held motion);
    /// 0 disables the coarse stage [m].
    pub coarse_voxel_m: f64,
}

impl Default for OdometryParams {
    fn default() -> Self {
        Self {
            max_range_m: 100.0,
            min_range_m: 2.0,
            map_voxel_m: 1.0,
            scan_voxel_m: 0.6,
            k_neighbors: 0,
            max_points_per_voxel: 20,
            initial_threshold_m: 2.0,
            min_motion_m: 0.1,
            deskew: true,
            deskew_passes: 2,
            max_iterations: 30,
            covariance_inflation: 10.0,
            doubtful_match_deg: 0.6,
            coarse_voxel_m: 3.0,
        }
    }
}
