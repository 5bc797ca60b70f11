//! The classical closed-form solvers of `A X = X B`, each in its own file with its paper.
//!
//! All take the prepared motion pairs (informative ones: each must rotate) and return
//! `a_from_b`. They use every pair equally and have no noise model; the maximum-likelihood
//! solver ([`crate::mle`]) starts from them and weights each pair by its covariance.

pub mod daniilidis;
pub mod horaud;
pub mod park;
pub mod shiu;
pub mod translation;
pub mod tsai;

use crate::residual::PairData;
use lidarcal_core::{Mat3, Pose, Vec3};
use nalgebra::{Rotation3, Translation3, UnitQuaternion};

/// Why a closed form could not produce an estimate.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ClosedFormError {
    /// The motion does not determine the named part (e.g. all rotation axes parallel).
    #[error("degenerate motion: {0} not determined")]
    Degenerate(&'static str),
}

/// The closed-form methods, by their command-line names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClosedForm {
    /// Tsai & Lenz 1989.
    Tsai,
    /// Park & Martin 1994.
    Park,
    /// Daniilidis 1999.
    Daniilidis,
    /// Shiu & Ahmad 1989.
    Shiu,
    /// Horaud & Dornaika 1995.
    Horaud,
}

impl ClosedForm {
    /// Every closed form.
    pub const ALL: [ClosedForm; 5] = [
        Self::Tsai,
        Self::Park,
        Self::Daniilidis,
        Self::Shiu,
        Self::Horaud,
    ];

    /// Solve with this method.
    pub fn solve(self, pairs: &[&PairData]) -> Result<Pose, ClosedFormError> {
        match self {
            Self::Tsai => tsai::solve(pairs),
            Self::Park => park::solve(pairs),
            Self::Daniilidis => daniilidis::solve(pairs),
            Self::Shiu => shiu::solve(pairs),
            Self::Horaud => horaud::solve(pairs),
        }
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tsai => "tsai",
            Self::Park => "park",
            Self::Daniilidis => "daniilidis",
            Self::Shiu => "shiu",
            Self::Horaud => "horaud",
        }
    }
}

pub(crate) fn pose_from(r: &Mat3, t: &Vec3) -> Pose {
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Pose::from_parts(Translation3::from(*t), rot)
}
