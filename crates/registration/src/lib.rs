//! Scan registration with covariance, built from parts that vary independently (after
//! small_gicp): [`voxel`] downsampling, a kd-tree [`index`], per-point [`covariances`],
//! the residual [`factor`] (point-to-point, point-to-plane, GICP), robust [`kernel`]s, a serial
//! or parallel [`reduction`] of the normal equations, and the Gauss-Newton loop in [`register`].
//!
//! Transforms are `target_from_source`; perturbations are on the right, `T Exp([rho; phi])`
//! (translation first), as everywhere in lidarcal.

pub mod covariances;
pub mod factor;
pub mod index;
pub mod multiscale;
pub mod reduction;
pub mod register;
pub mod voxel;

pub use factor::Factor;
pub use lidarcal_core::Kernel;
pub use register::{
    register, PreparedCloud, RegistrationError, RegistrationParams, RegistrationResult,
};
