//! The pipeline: the only place that knows every stage. Each function takes data in memory
//! (or a source to read), runs the stages in order (odometry -> sync -> hand-eye) and returns
//! plain values with a [`Diagnostics`] of what was skipped or fixed. It never prints and never
//! exits: the binary parses flags, calls it, prints.
//!
//! * [`config`]: the one config tree, a section per stage, each stage's defaults and checks
//!   its own.
//! * [`odometry`]: the odometry of a scan folder (or any [`lidarcal_odometry::ScanSource`]).
//! * [`calibrate`]: tracks (trajectories with motion covariances) to motion pairs to the
//!   hand-eye estimate of a pair, and its `result.json`.
//! * [`snapshot`]: a parked rig's extrinsics from one scan per lidar per scene.
//! * [`simulate`]: the simulator's config schema, a simulated run written to disk, `truth.json`.
//! * [`demo`]: all of it on a simulated rig, measured against the truth.
//! * [`output`]: output folders that are lidarcal's or empty, and outputs that are never inputs.

pub mod calibrate;
pub mod clock;
pub mod config;
pub mod demo;
pub mod diagnostics;
pub mod error;
pub mod evaluate;
pub mod evidence;
pub mod export;
pub mod odometry;
pub mod output;
pub mod progress;
pub mod recording;
pub mod report;
pub mod result;
pub mod rig;
pub mod simulate;
pub mod snapshot;
pub mod source;
pub mod window_params;

pub use config::Config;
pub use diagnostics::{Diagnostics, Warning};
pub use error::PipelineError;
pub use lidarcal_bag as bag;
pub use progress::{Progress, Silent};
