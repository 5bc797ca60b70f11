//! Per-lidar odometry, after KISS-ICP (Vizzo et al. 2023): each scan is deskewed with the
//! constant-velocity model, downsampled, and registered to a local map of the previous scans
//! from the constant-velocity prediction, with a correspondence threshold that adapts to the
//! prediction's recent errors (KISS-ICP sec. III-C). The map is a hash of voxels, each holding
//! the Gaussian of its points (mean and averaged GICP covariance, as in VGICP, Koide et al.
//! 2021), so that a correspondence is one hash lookup instead of a neighbour search.
//!
//! Two entry points: [`run_sequence`] for a whole recording (reading ahead on a second
//! thread, stamping each pose at its sweep's middle, and the second deskewing pass), and
//! [`Odometry::process`] for one online pass, scan by scan.

pub mod adaptive_threshold;
pub mod deskew;
pub mod gaussian_map;
pub mod odometry;
pub mod params;
pub mod scene;
pub mod sequence;
pub mod velocity;
pub mod vgicp;

pub use odometry::{FrameResult, Odometry, OdometryError, PreparedScan, TimedScan};
pub use params::{Fitted, OdometryParams, ParamsError};
pub use scene::Scene;
pub use sequence::{
    run_sequence, OdometryRun, ReadScan, ScanReadError, ScanSource, SequenceError, SequenceFrame,
};
