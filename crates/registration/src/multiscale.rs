//! Coarse-to-fine registration for poor initial guesses: each stage downsamples both clouds
//! (voxel centroids), estimates covariances and registers from the previous stage's result
//! with its own correspondence distance and kernel.

use crate::register::{
    register, PreparedCloud, RegistrationError, RegistrationParams, RegistrationResult,
};
use crate::voxel::voxel_downsample_centroid;
use crate::{Factor, Kernel};
use lidarcal_core::{Pose, Vec3};

/// One stage of [`register_multiscale`].
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// Voxel size [m].
    pub voxel_m: f64,
    /// Neighbours for covariances.
    pub k_neighbors: usize,
    /// Registration settings of the stage.
    pub params: RegistrationParams,
}

impl Stage {
    fn new(voxel_m: f64, max_m: f64, kernel: Kernel) -> Self {
        Self {
            voxel_m,
            k_neighbors: 10,
            params: RegistrationParams {
                factor: Factor::Gicp,
                kernel,
                max_correspondence_m: max_m,
                ..Default::default()
            },
        }
    }

    /// Stages for tens of degrees and decimetres of initial error (BALM-like hand-held scans):
    /// 1 m voxels with 5 m correspondences, then 0.5/2, 0.25/1 and 0.1/0.5.
    pub fn wide_basin() -> Vec<Stage> {
        vec![
            Stage::new(1.0, 5.0, Kernel::Huber(1.0)),
            Stage::new(0.5, 2.0, Kernel::Huber(0.5)),
            Stage::new(0.25, 1.0, Kernel::None),
            Stage::new(0.1, 0.5, Kernel::None),
        ]
    }
}

/// Register raw `source` points to raw `target` points through `stages`.
pub fn register_multiscale(
    target: &[Vec3],
    source: &[Vec3],
    initial: &Pose,
    stages: &[Stage],
) -> Result<RegistrationResult, RegistrationError> {
    let mut t = *initial;
    let mut last = None;
    for s in stages {
        let tp = PreparedCloud::new(voxel_downsample_centroid(target, s.voxel_m), s.k_neighbors);
        let sp = PreparedCloud::new(voxel_downsample_centroid(source, s.voxel_m), s.k_neighbors);
        let r = register(&tp, &sp, &t, &s.params)?;
        t = r.target_from_source;
        last = Some(r);
    }
    last.ok_or(RegistrationError::Empty("stage list"))
}
