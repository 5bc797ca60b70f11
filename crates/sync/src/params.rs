//! The parameters of time association and of motion pairs, their defaults and their checks.

use lidarcal_core::params::{check_fields, field, non_negative, positive, Field, ParamError};
use serde::{Deserialize, Serialize};

/// How the errors of consecutive odometry steps relate (see [`crate::covariance`]).
///
/// The default is [`StepErrors::MapAnchored`]: what `lidarcal odometry` and KISS-ICP produce.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepErrors {
    /// Independent steps (scan-to-scan odometry): covariances compound.
    #[serde(rename = "steps")]
    Independent,
    /// Steps registered to a common map: pose errors do not accumulate over short spans.
    #[default]
    #[serde(rename = "map")]
    MapAnchored,
}

impl StepErrors {
    /// The names a config file and the command line use.
    pub const NAMES: [&'static str; 2] = ["map", "steps"];

    /// From its name (`map` or `steps`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "map" => Some(Self::MapAnchored),
            "steps" => Some(Self::Independent),
            _ => None,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::MapAnchored => "map",
            Self::Independent => "steps",
        }
    }
}

/// How b's pose at a's stamp is found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Matching {
    /// SE(3) interpolation between b's two poses around a's stamp (b's pose itself at an
    /// equal stamp), across gaps up to `max_gap_s`: the default, whatever the stamps.
    #[default]
    Interpolate,
    /// b's nearest pose within `max_dt_s`, as it is (a pose of b may serve several of a's:
    /// counted and warned).
    Nearest,
}

impl Matching {
    /// The names a config file and the command line use.
    pub const NAMES: [&'static str; 2] = ["interpolate", "nearest"];

    /// From its name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "interpolate" => Some(Self::Interpolate),
            "nearest" => Some(Self::Nearest),
            _ => None,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Interpolate => "interpolate",
            Self::Nearest => "nearest",
        }
    }
}

/// Parameters of [`crate::associate`] (the `association` section of the config tree).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssociationParams {
    /// How b's pose at a's stamp is found; the tolerances never change it.
    pub matching: Matching,
    /// Nearest-stamp tolerance of [`Matching::Nearest`] [s]; `auto`: [`AUTO_DT_PERIODS`] of
    /// b's sample period.
    pub max_dt_s: AutoSeconds,
    /// Largest gap between the two b poses an interpolation may bridge [s]; `auto`:
    /// [`AUTO_GAP_PERIODS`] of b's sample period (one pose missed, not two).
    pub max_gap_s: AutoSeconds,
    /// Clock offset of b: a stamp t on b's clock is t - d on a's clock [s].
    pub time_offset_s: f64,
}

impl Default for AssociationParams {
    fn default() -> Self {
        Self {
            matching: Matching::Interpolate,
            max_dt_s: AutoSeconds::Auto,
            max_gap_s: AutoSeconds::Auto,
            time_offset_s: 0.0,
        }
    }
}

/// `max_gap_s = "auto"` bridges gaps up to this many of b's sample periods: 0.25 s at 10 Hz,
/// 1.25 s for keyframes every half second.
pub const AUTO_GAP_PERIODS: f64 = 2.5;
/// `max_dt_s = "auto"` takes b's nearest pose within this fraction of its sample period: 1 ms
/// at 10 Hz.
pub const AUTO_DT_PERIODS: f64 = 0.01;

/// The association's tolerances in seconds, `auto` resolved for b's sample period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tolerances {
    /// Nearest-stamp tolerance [s].
    pub max_dt_s: f64,
    /// Largest gap an interpolation bridges [s].
    pub max_gap_s: f64,
}

impl AssociationParams {
    /// The tolerances for a trajectory of b sampled every `period_s`.
    pub fn tolerances(&self, period_s: f64) -> Tolerances {
        let resolve = |v: AutoSeconds, periods: f64| match v {
            AutoSeconds::Seconds(s) => s,
            AutoSeconds::Auto => periods * period_s,
        };
        Tolerances {
            max_dt_s: resolve(self.max_dt_s, AUTO_DT_PERIODS),
            max_gap_s: resolve(self.max_gap_s, AUTO_GAP_PERIODS),
        }
    }

    /// The section's name in the config tree.
    pub const SECTION: &'static str = "association";

    /// Every number's range.
    pub const BOUNDS: &'static [Field<Self>] = &[
        field("max_dt_s", 1e-9, 1.0, |p| p.max_dt_s.seconds()),
        field("max_gap_s", 1e-6, 60.0, |p| p.max_gap_s.seconds()),
        field("time_offset_s", -1e6, 1e6, |p| Some(p.time_offset_s)),
    ];

    /// Check every value; the error names the parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let AutoSeconds::Seconds(s) = self.max_dt_s {
            positive(Self::SECTION, "max_dt_s", s)?;
        }
        if let AutoSeconds::Seconds(s) = self.max_gap_s {
            positive(Self::SECTION, "max_gap_s", s)?;
        }
        if !self.time_offset_s.is_finite() {
            return Err(ParamError::new(
                Self::SECTION,
                "time_offset_s",
                format!(
                    "must be a finite number of seconds, got {}",
                    self.time_offset_s
                ),
            ));
        }
        check_fields(Self::SECTION, Self::BOUNDS, self)
    }
}

/// A time a parameter gives in seconds, or `auto`: chosen from the data (for the association's
/// tolerances, in sample periods of the trajectories given; for the pair interval, from the
/// motion, see `lidarcal_pipeline::calibrate`).
///
/// In a config file `"auto"` or a number of seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum AutoSeconds {
    /// Chosen from the data.
    #[default]
    Auto,
    /// This many seconds.
    Seconds(f64),
}

/// The shortest time a motion pair spans: chosen from the motion, or given (`0`: consecutive
/// poses).
pub type PairInterval = AutoSeconds;

impl AutoSeconds {
    /// The given seconds, or `auto` when chosen from the data.
    pub fn seconds(&self) -> Option<f64> {
        match *self {
            Self::Auto => None,
            Self::Seconds(s) => Some(s),
        }
    }

    /// From a command-line value: `auto` or a number of seconds.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text.trim() == "auto" {
            return Ok(Self::Auto);
        }
        text.trim()
            .parse::<f64>()
            .map(Self::Seconds)
            .map_err(|_| format!("expected `auto` or a number of seconds, got `{text}`"))
    }
}

impl std::fmt::Display for AutoSeconds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Auto => write!(f, "auto"),
            Self::Seconds(s) => write!(f, "{s}"),
        }
    }
}

impl Serialize for AutoSeconds {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Self::Auto => s.serialize_str("auto"),
            Self::Seconds(v) => s.serialize_f64(v),
        }
    }
}

impl<'de> Deserialize<'de> for AutoSeconds {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(f64),
            Integer(i64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Number(v) => Ok(Self::Seconds(v)),
            Raw::Integer(v) => Ok(Self::Seconds(v as f64)),
            Raw::Text(t) if t == "auto" => Ok(Self::Auto),
            Raw::Text(t) => Err(serde::de::Error::custom(format!(
                "expected \"auto\" or a number of seconds, got \"{t}\""
            ))),
        }
    }
}

/// How motion pairs are formed from two associated trajectories (the `pairs` section).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairParams {
    /// Shortest time a pair spans [s]: one pair starts at every associated pose and ends at
    /// the first one this long after it (see [`crate::motion_pairs_spanning`]); 0 uses
    /// consecutive poses; `auto` (the default) chooses it from the motion.
    pub interval_s: PairInterval,
    /// How the given step covariances relate over a pair spanning several steps.
    pub step_errors: StepErrors,
}

impl Default for PairParams {
    fn default() -> Self {
        Self {
            interval_s: PairInterval::Auto,
            step_errors: StepErrors::MapAnchored,
        }
    }
}

impl PairParams {
    /// The section's name in the config tree.
    pub const SECTION: &'static str = "pairs";

    /// Every number's range (a pair spanning more than a minute holds no motion the
    /// odometry's drift has not spoilt).
    pub const BOUNDS: &'static [Field<Self>] =
        &[field("interval_s", 0.0, 60.0, |p| match p.interval_s {
            PairInterval::Auto => None,
            PairInterval::Seconds(s) => Some(s),
        })];

    /// Check every value; the error names the parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let PairInterval::Seconds(s) = self.interval_s {
            non_negative(Self::SECTION, "interval_s", s)?;
        }
        check_fields(Self::SECTION, Self::BOUNDS, self)
    }
}

/// Estimating b's clock offset (the `time` section): a coarse offset from the angular speeds'
/// correlation over the whole recording, then the fine one jointly with the extrinsic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimeParams {
    /// Estimate the offset; `false` keeps `association.time_offset_s` as given.
    pub estimate: bool,
    /// Search the coarse offset only within `association.time_offset_s +- max_offset_s` [s];
    /// absent: every offset at which the recordings overlap.
    pub max_offset_s: Option<f64>,
    /// A lag counts only where the recordings share at least this fraction of the shorter
    /// one's samples.
    pub min_overlap_fraction: f64,
    /// Below this normalised correlation of the angular speeds the coarse search does not
    /// determine the offset (it is kept at `association.time_offset_s`).
    pub min_correlation: f64,
    /// The joint estimate's standard deviation above which the motion is taken not to
    /// determine the offset [s] (it is then held at the coarse value).
    pub max_std_s: f64,
    /// Rounds of (pairs at the offset, hand-eye, joint offset step) at most.
    pub max_iterations: usize,
    /// An offset step below this ends the rounds [s].
    pub tolerance_s: f64,
    /// Test whether b's clock runs at another rate than a's (clocks that drift apart), and
    /// estimate the rate with the offset when the data show one; `false`: one constant offset.
    pub estimate_rate: bool,
    /// Test whether b's clock jumped during the recording (a clock set by NTP or a new PTP
    /// master), and estimate the jump with the offset when the data show one; `false`: no
    /// jump is looked for.
    pub estimate_jump: bool,
    /// The spread of b's clock rate against a's before the data, when it is estimated with a
    /// jump: a short recording cannot tell a rate from a jump, and a rate without bounds would
    /// leave the jump's size free (two undisciplined crystal clocks: tens of ppm) [ppm].
    pub rate_prior_ppm: f64,
}

impl Default for TimeParams {
    fn default() -> Self {
        Self {
            estimate: true,
            max_offset_s: None,
            min_overlap_fraction: 0.5,
            min_correlation: 0.5,
            max_std_s: 0.01,
            max_iterations: 8,
            tolerance_s: 1e-5,
            estimate_rate: true,
            estimate_jump: true,
            rate_prior_ppm: 100.0,
        }
    }
}

impl TimeParams {
    /// The section's name in the config tree.
    pub const SECTION: &'static str = "time";

    /// Every number's range (each round of `max_iterations` is a hand-eye solve).
    pub const BOUNDS: &'static [Field<Self>] = &[
        field("max_offset_s", 0.0, 1e6, |p| p.max_offset_s),
        field("min_overlap_fraction", 0.0, 1.0, |p| {
            Some(p.min_overlap_fraction)
        }),
        field("min_correlation", -1.0, 1.0, |p| Some(p.min_correlation)),
        field("max_std_s", 1e-9, 10.0, |p| Some(p.max_std_s)),
        field("max_iterations", 1.0, 50.0, |p| {
            Some(p.max_iterations as f64)
        }),
        field("tolerance_s", 1e-9, 1.0, |p| Some(p.tolerance_s)),
        field("rate_prior_ppm", 1e-3, 1e5, |p| Some(p.rate_prior_ppm)),
    ];

    /// Check every value; the error names the parameter.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let Some(m) = self.max_offset_s {
            non_negative(Self::SECTION, "max_offset_s", m)?;
        }
        if !(0.0..=1.0).contains(&self.min_overlap_fraction) {
            return Err(ParamError::new(
                Self::SECTION,
                "min_overlap_fraction",
                format!("must be in [0, 1], got {}", self.min_overlap_fraction),
            ));
        }
        if !(-1.0..=1.0).contains(&self.min_correlation) {
            return Err(ParamError::new(
                Self::SECTION,
                "min_correlation",
                format!("must be in [-1, 1], got {}", self.min_correlation),
            ));
        }
        positive(Self::SECTION, "max_std_s", self.max_std_s)?;
        positive(Self::SECTION, "rate_prior_ppm", self.rate_prior_ppm)?;
        positive(Self::SECTION, "tolerance_s", self.tolerance_s)?;
        if self.max_iterations == 0 {
            return Err(ParamError::new(
                Self::SECTION,
                "max_iterations",
                "must be at least 1",
            ));
        }
        check_fields(Self::SECTION, Self::BOUNDS, self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_the_parameter() {
        AssociationParams::default().validate().unwrap();
        TimeParams::default().validate().unwrap();
        let e = TimeParams {
            min_overlap_fraction: 1.5,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("time.min_overlap_fraction"));
        PairParams::default().validate().unwrap();
        let e = AssociationParams {
            max_dt_s: AutoSeconds::Seconds(0.0),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e
            .to_string()
            .starts_with("association.max_dt_s: must be a positive"));
        let e = PairParams {
            interval_s: PairInterval::Seconds(-1.0),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().starts_with("pairs.interval_s"));
    }
}
