//! Synthetic data with exact truth: smooth rigid-body motion and second-sensor cases for
//! hand-eye calibration. The point-cloud simulator of an underground robot builds on this.

pub mod motion;
pub mod second_sensor;

pub use motion::{smooth_trajectory, MotionProfile};
pub use second_sensor::{make_case, CaseParams, HandEyeCase};
