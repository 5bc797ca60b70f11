//! Parameters of the hand-eye stage, with their defaults in one place.

/// How the extrinsic is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Sample consensus, then weighted Levenberg-Marquardt on SE(3) (the default).
    Mle,
    /// One of the closed forms, used alone.
    ClosedForm(crate::closed_form::ClosedForm),
}

impl Method {
    /// Parse a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        use crate::closed_form::ClosedForm as C;
        Some(match name {
            "mle" => Self::Mle,
            "tsai" => Self::ClosedForm(C::Tsai),
            "park" => Self::ClosedForm(C::Park),
            "daniilidis" => Self::ClosedForm(C::Daniilidis),
            "shiu" => Self::ClosedForm(C::Shiu),
            "horaud" => Self::ClosedForm(C::Horaud),
            _ => return None,
        })
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mle => "mle",
            Self::ClosedForm(c) => c.name(),
        }
    }

    /// All accepted names.
    pub const NAMES: [&'static str; 6] = ["mle", "tsai", "park", "daniilidis", "shiu", "horaud"];
}

/// Robust kernel applied to the Mahalanobis norm of each pair's residual.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kernel {
    /// Plain least squares.
    None,
    /// Huber with the given threshold on the Mahalanobis norm.
    Huber(f64),
}

/// Parameters of [`crate::calibrate`].
#[derive(Clone, Debug, PartialEq)]
pub struct HandEyeParams {
    /// The estimator.
    pub method: Method,
    /// A pair whose motions both rotate less than this is not used by the closed forms and
    /// the consensus, whose rotation axes it cannot define [deg].
    pub min_rotation_deg: f64,
    /// A pair that also translates less than this carries no information at all and is
    /// dropped everywhere [m].
    pub min_translation_m: f64,
    /// Minimum number of rotating pairs.
    pub min_informative_pairs: usize,
    /// The seed's covariance test: reject a pair when a motion's translation standard
    /// deviation (square root of the largest translation variance) exceeds this [m].
    pub max_translation_std_m: f64,
    /// ... or when its largest rotation standard deviation exceeds this [deg].
    pub max_rotation_std_deg: f64,
    /// Pairs whose squared Mahalanobis residual exceeds this are outliers (chi-square, 6 dof;
    /// 27.86 is the 0.9999 quantile).
    pub outlier_chi2: f64,
    /// Robust kernel of the final refinement.
    pub kernel: Kernel,
    /// Sample-consensus settings.
    pub consensus: crate::consensus::ConsensusParams,
    /// Observability settings.
    pub observability: crate::observability::ObservabilityParams,
    /// Levenberg-Marquardt settings.
    pub lm: crate::mle::LmParams,
    /// Re-weighting rounds (outlier gate, noise re-estimate, covariance propagation at the
    /// new estimate).
    pub reweighting_rounds: usize,
}

impl Default for HandEyeParams {
    fn default() -> Self {
        Self {
            method: Method::Mle,
            min_rotation_deg: 0.1,
            min_translation_m: 1e-3,
            min_informative_pairs: 3,
            max_translation_std_m: 0.2,
            max_rotation_std_deg: 2.0,
            outlier_chi2: 27.86,
            kernel: Kernel::Huber(4.1),
            consensus: Default::default(),
            observability: Default::default(),
            lm: Default::default(),
            reweighting_rounds: 4,
        }
    }
}
