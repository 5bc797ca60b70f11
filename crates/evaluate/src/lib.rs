//! Is a calibration right? An external check whose assumptions differ from the optimiser's:
//! in local windows along the run (a few seconds of scans about an instant, placed by the
//! reference's odometry, so that its drift over the run does not blur them), each lidar's
//! points are judged against the others' surfaces and the free space their rays saw, and the
//! merged local map's entropy and planes are measured (`metrics`). Each metric's uncertainty
//! comes from its spread over the windows (`stats`, a bootstrap), so that two calibrations
//! are compared with a confidence; the curves of each metric along each axis (`sensitivity`)
//! show how sharply the data pin each component.

mod case;
pub mod metrics;
pub mod params;
pub mod sensitivity;
pub mod stats;
mod window;

pub use case::Case;
pub use metrics::{Metric, Values};
pub use params::EvaluateParams;
pub use sensitivity::{curves, moved, Axis, Curve, MetricCurve};
pub use stats::{compare, summarize, Comparison, Summary};
pub use window::{LidarScan, Placement, Window};
