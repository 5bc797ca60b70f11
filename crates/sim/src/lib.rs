//! Synthetic data with exact truth: smooth rigid-body motion and second-sensor cases for
//! hand-eye calibration; procedural worlds (an underground tunnel, a flat hall) ray-cast by
//! spinning lidar models with motion distortion.

pub mod lidar;
pub mod motion;
pub mod raycast;
pub mod rig;
pub mod second_sensor;
pub mod world;

pub use motion::{smooth_trajectory, MotionProfile};
pub use second_sensor::{make_case, CaseParams, HandEyeCase};
