//! Hand-eye calibration of two rigidly joined sensors, `A_i X = X B_i`, with
//! `X = lidar_a_from_lidar_b`, `A_i = a0_from_a1` and `B_i = b0_from_b1` consecutive motions.
//!
//! * [`closed_form`]: Tsai-Lenz, Park-Martin, Horaud-Dornaika, Shiu-Ahmad, Daniilidis.
//! * [`consensus`]: screw-congruence pre-test and least-median sample consensus.
//! * [`mle`]: Levenberg-Marquardt on SE(3) weighted by each pair's propagated covariance.
//! * [`observability`]: which directions the motion determines, and why not.
//! * [`serial`]: the estimate's covariance with pairs correlated in time (HAC sandwich).
//! * [`bound`]: the Cramer-Rao lower bound of the consecutive-pair model.
//! * [`shares`]: each pair's share of the normal equations, for estimates over parts of a recording.
//! * [`calibrate`]: all of it in order, returning a [`HandEyeSolution`].
//!
//! No I/O, no printing: degenerate input comes back as a value or a [`HandEyeError`].

pub mod bound;
pub mod closed_form;
pub mod components;
pub mod consensus;
pub mod error;
mod held;
pub mod loop_consistency;
pub mod mle;
pub mod noise;
pub mod noise_estimate;
pub mod noise_information;
pub mod observability;
pub mod params;
pub mod residual;
mod robust;
pub mod select;
pub mod serial;
pub mod shares;
pub mod solve;
pub mod split;
pub mod time_offset;

pub use error::HandEyeError;
pub use params::{HandEyeParams, Kernel, Method};
pub use solve::{calibrate, HandEyeSolution, Prior, UNOBSERVABLE_VARIANCE};
