//! Scan registration with covariance, built from parts that vary independently (after
//! small_gicp): [`voxel`] downsampling, a kd-tree [`index`], per-point [`covariances`],
//! the residual's weight [`factor`] (point-to-point, point-to-plane, GICP), the [`target`] seam
//! (a kd-tree or a Gaussian voxel map; the residual and the normal equations written once), a
//! serial or parallel [`reduction`], and the registration in [`register`].
//!
//! Transforms are `target_from_source`; perturbations are on the right, `T Exp([rho; phi])`
//! (translation first), as everywhere in lidarcal.

pub mod covariances;
pub mod factor;
pub mod index;
pub mod multiscale;
pub mod reduction;
pub mod register;
pub mod target;
pub mod voxel;

pub use factor::Factor;
pub use lidarcal_core::Kernel;
pub use register::{
    register, PreparedCloud, RegistrationError, RegistrationParams, RegistrationResult,
};
pub use target::{Element, KernelOn, Linearization, Target};
