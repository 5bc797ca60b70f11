//! Core types of lidarcal: the Lie groups SO(3) and SE(3), time-stamped trajectories,
//! motion pairs and the calibration result schema shared by every command.
//!
//! Everything else in the workspace depends on this crate; it depends on nothing of ours.
//! See [`lie`] for the one tangent convention used everywhere.

pub mod drift;
pub mod extrinsic;
pub mod information;
pub mod kernel;
pub mod lie;
pub mod motion;
pub mod name;
pub mod params;
pub mod pointcloud;
pub mod result;
pub mod solver;
pub mod trajectory;

pub use extrinsic::{Extrinsic, FramePair};
pub use information::{covariance_from_information, UNKNOWN_VARIANCE};
pub use kernel::Kernel;
pub use lie::{se3, so3, Mat3, Mat6, Mat7, Pose, Vec3, Vec6, Vec7};
pub use motion::{MotionPair, MotionPairs};
pub use name::{check_name, NameError};
pub use params::ParamError;
pub use pointcloud::PointCloud;
pub use result::CalibrationResult;
pub use trajectory::{StampedPose, Trajectory};
