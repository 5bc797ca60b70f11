//! File formats of lidarcal. Every reader names the file and line of a problem, never panics,
//! and reports what it skipped or fixed in a report the caller can show.

pub mod covariance;
pub mod error;
pub mod lines;
pub mod pointcloud;
pub mod result_json;
pub mod trajectory;

pub use error::IoError;
pub use trajectory::{
    parse_trajectory, read_trajectory, write_tum, TrajectoryFormat, TrajectoryReport,
};
