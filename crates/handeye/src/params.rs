//! Parameters of the hand-eye stage (the `handeye` section of the config tree), with their
//! defaults, written once, and their checks. Every sub-stage's parameters live here, so that
//! the stages import their parameters and the parameters import no stage.

use lidarcal_core::params::{check_fields, field, positive, Field, ParamError};
pub use lidarcal_core::Kernel;
use serde::{Deserialize, Serialize};

/// How the extrinsic is estimated (`method = "mle"`, or a closed form's name).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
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

impl TryFrom<String> for Method {
    type Error = String;
    fn try_from(name: String) -> Result<Self, String> {
        Self::from_name(&name).ok_or_else(|| {
            format!(
                "unknown method '{name}': expected one of {}",
                Self::NAMES.join(", ")
            )
        })
    }
}

impl From<Method> for String {
    fn from(m: Method) -> String {
        m.name().to_string()
    }
}

/// Parameters of [`crate::calibrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// Robust kernel of the final refinement, on the Mahalanobis norm of each pair's
    /// residual ([`HUBER_THRESHOLD`] by default).
    pub kernel: Kernel,
    /// Sample-consensus settings.
    pub consensus: ConsensusParams,
    /// Observability settings.
    pub observability: ObservabilityParams,
    /// Levenberg-Marquardt settings.
    pub lm: LmParams,
    /// Re-weighting rounds (outlier gate, noise re-estimate, covariance propagation at the
    /// new estimate).
    pub reweighting_rounds: usize,
}

/// Huber threshold on a pair's Mahalanobis norm: a residual of 6 standard-normal components
/// has norm `sqrt(chi2_6)`, whose 0.9 quantile is 3.26 and 0.975 quantile 3.80; at 4.1 (the
/// 0.99 quantile) fewer than 1% of inlier pairs are down-weighted, so the kernel costs the
/// estimate almost no efficiency while an outlier's pull grows only linearly.
pub const HUBER_THRESHOLD: f64 = 4.1;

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
            kernel: Kernel::Huber(HUBER_THRESHOLD),
            consensus: Default::default(),
            observability: Default::default(),
            lm: Default::default(),
            reweighting_rounds: 4,
        }
    }
}

/// Parameters of [`crate::consensus::consensus`] (`handeye.consensus`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConsensusParams {
    /// Hypotheses drawn.
    pub hypotheses: usize,
    /// Pairs the score is computed on (a fixed, evenly spaced subset).
    pub score_subset: usize,
    /// Screw congruence: largest rotation-angle difference [deg].
    pub screw_angle_tol_deg: f64,
    /// Screw congruence: largest difference of translation along the axis [m].
    pub screw_pitch_tol_m: f64,
    /// Scale that makes rotation and translation residuals comparable in the score [m/rad].
    pub score_length_m: f64,
    /// Random seed (the result is deterministic for a given seed).
    pub seed: u64,
    /// Ridge of the translation solve, damping directions the motion does not determine
    /// towards zero (relative to the largest eigenvalue).
    pub translation_ridge: f64,
}

impl Default for ConsensusParams {
    fn default() -> Self {
        Self {
            hypotheses: 64,
            score_subset: 300,
            screw_angle_tol_deg: 2.0,
            screw_pitch_tol_m: 0.1,
            score_length_m: 1.0,
            seed: 7,
            translation_ridge: 1e-3,
        }
    }
}

/// Parameters of [`crate::observability::analyse`] (`handeye.observability`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservabilityParams {
    /// Metres per radian used to compare rotation with translation [m/rad].
    pub length_scale_m: f64,
    /// A direction whose standard deviation exceeds this is unobservable [m, or m-equivalent].
    pub max_std: f64,
    /// ... or whose rotation part's standard deviation exceeds this [deg]: beyond a few
    /// degrees the linearised cost no longer describes the estimate's error (a straight drive
    /// determines the rotation about its direction of travel only through the noise, and one
    /// came out 130 deg off at a stated 13 deg; 13 deg was within `max_std`'s 0.25 rad).
    pub max_rotation_std_deg: f64,
    /// ... or whose eigenvalue is below this fraction of the largest.
    pub relative_floor: f64,
    /// Rotation axes count as parallel when the angle-weighted spread of their directions
    /// around the common axis is below this [deg] (KITTI 00, a car: 14 deg; hand-held: 20+).
    pub parallel_axes_deg: f64,
}

impl Default for ObservabilityParams {
    fn default() -> Self {
        Self {
            length_scale_m: 1.0,
            max_std: 0.25,
            max_rotation_std_deg: 5.0,
            relative_floor: 1e-9,
            parallel_axes_deg: 15.0,
        }
    }
}

/// Parameters of the Levenberg-Marquardt refinement ([`crate::mle::refine`], `handeye.lm`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmParams {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when the step norm falls below this.
    pub step_tolerance: f64,
    /// Initial damping, relative to the diagonal of the normal matrix.
    pub initial_lambda: f64,
    /// Eigen-directions of the normal matrix below this fraction of the largest eigenvalue
    /// are not updated (a truncated pseudo-inverse), so that undetermined directions stay put.
    pub truncation: f64,
}

impl Default for LmParams {
    fn default() -> Self {
        Self {
            max_iterations: 60,
            step_tolerance: 1e-11,
            initial_lambda: 1e-6,
            truncation: 1e-12,
        }
    }
}

impl HandEyeParams {
    /// The section's name in the config tree.
    pub const SECTION: &'static str = "handeye";

    /// Every number's range: the consensus costs hypotheses x score_subset pair scores per
    /// round, the refinement iterations x rounds solves; no value makes either crawl.
    pub const BOUNDS: &'static [Field<Self>] = &[
        field("min_rotation_deg", 0.0, 90.0, |p| Some(p.min_rotation_deg)),
        field("min_translation_m", 0.0, 10.0, |p| {
            Some(p.min_translation_m)
        }),
        field("min_informative_pairs", 2.0, 1e5, |p| {
            Some(p.min_informative_pairs as f64)
        }),
        field("max_translation_std_m", 1e-6, 100.0, |p| {
            Some(p.max_translation_std_m)
        }),
        field("max_rotation_std_deg", 1e-6, 180.0, |p| {
            Some(p.max_rotation_std_deg)
        }),
        field("outlier_chi2", 1.0, 1e6, |p| Some(p.outlier_chi2)),
        field("kernel", 1e-3, 1e3, |p| match p.kernel {
            Kernel::None => None,
            Kernel::Huber(k) | Kernel::GemanMcClure(k) => Some(k),
        }),
        field("reweighting_rounds", 0.0, 20.0, |p| {
            Some(p.reweighting_rounds as f64)
        }),
        field("consensus.hypotheses", 1.0, 4096.0, |p| {
            Some(p.consensus.hypotheses as f64)
        }),
        field("consensus.score_subset", 1.0, 5000.0, |p| {
            Some(p.consensus.score_subset as f64)
        }),
        field("consensus.screw_angle_tol_deg", 1e-6, 180.0, |p| {
            Some(p.consensus.screw_angle_tol_deg)
        }),
        field("consensus.screw_pitch_tol_m", 1e-6, 10.0, |p| {
            Some(p.consensus.screw_pitch_tol_m)
        }),
        field("consensus.score_length_m", 1e-3, 100.0, |p| {
            Some(p.consensus.score_length_m)
        }),
        field("consensus.translation_ridge", 0.0, 1.0, |p| {
            Some(p.consensus.translation_ridge)
        }),
        field("observability.length_scale_m", 1e-3, 100.0, |p| {
            Some(p.observability.length_scale_m)
        }),
        field("observability.max_std", 1e-9, 1e3, |p| {
            Some(p.observability.max_std)
        }),
        field("observability.max_rotation_std_deg", 1e-6, 180.0, |p| {
            Some(p.observability.max_rotation_std_deg)
        }),
        field("observability.relative_floor", 0.0, 1.0, |p| {
            Some(p.observability.relative_floor)
        }),
        field("observability.parallel_axes_deg", 1e-6, 90.0, |p| {
            Some(p.observability.parallel_axes_deg)
        }),
        field("lm.max_iterations", 1.0, 1000.0, |p| {
            Some(p.lm.max_iterations as f64)
        }),
        field("lm.step_tolerance", 0.0, 1.0, |p| Some(p.lm.step_tolerance)),
        field("lm.initial_lambda", 0.0, 1e6, |p| Some(p.lm.initial_lambda)),
        field("lm.truncation", 0.0, 1.0, |p| Some(p.lm.truncation)),
    ];

    /// Check every value; the error names the parameter (`handeye.min_rotation_deg`).
    pub fn validate(&self) -> Result<(), ParamError> {
        let s = Self::SECTION;
        positive(s, "max_translation_std_m", self.max_translation_std_m)?;
        positive(s, "max_rotation_std_deg", self.max_rotation_std_deg)?;
        positive(s, "outlier_chi2", self.outlier_chi2)?;
        for (name, v) in [
            ("min_rotation_deg", self.min_rotation_deg),
            ("min_translation_m", self.min_translation_m),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(ParamError::new(
                    s,
                    name,
                    format!("must be a non-negative number, got {v}"),
                ));
            }
        }
        if self.min_informative_pairs < 2 {
            return Err(ParamError::new(
                s,
                "min_informative_pairs",
                format!(
                    "must be at least 2 (two rotation axes determine a rotation), got {}",
                    self.min_informative_pairs
                ),
            ));
        }
        match self.kernel {
            Kernel::None => {}
            Kernel::Huber(k) | Kernel::GemanMcClure(k) => positive(s, "kernel", k)?,
        }
        let c = &self.consensus;
        for (name, v) in [
            ("consensus.hypotheses", c.hypotheses),
            ("consensus.score_subset", c.score_subset),
        ] {
            if v == 0 {
                return Err(ParamError::new(s, name, "must be at least 1"));
            }
        }
        positive(s, "consensus.screw_angle_tol_deg", c.screw_angle_tol_deg)?;
        positive(s, "consensus.screw_pitch_tol_m", c.screw_pitch_tol_m)?;
        positive(s, "consensus.score_length_m", c.score_length_m)?;
        let o = &self.observability;
        positive(s, "observability.length_scale_m", o.length_scale_m)?;
        positive(s, "observability.max_std", o.max_std)?;
        positive(
            s,
            "observability.max_rotation_std_deg",
            o.max_rotation_std_deg,
        )?;
        positive(s, "observability.parallel_axes_deg", o.parallel_axes_deg)?;
        if self.lm.max_iterations == 0 {
            return Err(ParamError::new(
                s,
                "lm.max_iterations",
                "must be at least 1",
            ));
        }
        check_fields(s, Self::BOUNDS, self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let d = HandEyeParams::default();
        d.validate().unwrap();
        let text = toml::to_string(&d).unwrap();
        let back: HandEyeParams = toml::from_str(&text).unwrap();
        assert_eq!(back, d);
        let p: HandEyeParams =
            toml::from_str("method = \"park\"\n[consensus]\nseed = 3\n").unwrap();
        assert_eq!(p.method.name(), "park");
        assert_eq!(p.consensus.seed, 3);
        assert_eq!(p.consensus.hypotheses, d.consensus.hypotheses);
        assert!(toml::from_str::<HandEyeParams>("method = \"magic\"\n").is_err());
        assert!(toml::from_str::<HandEyeParams>("colour = 1\n").is_err());
    }

    #[test]
    fn bad_values_name_the_parameter() {
        let e = HandEyeParams {
            max_rotation_std_deg: 0.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(
            e.to_string().starts_with("handeye.max_rotation_std_deg"),
            "{e}"
        );
    }
}
