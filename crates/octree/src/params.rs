//! The occupancy model's parameters: OctoMap's sensor model and clamping, in probabilities.

use lidarcal_core::params::{check_fields, field, Field, ParamError};
use serde::{Deserialize, Serialize};

/// OctoMap's occupancy model (its defaults): each ray's end raises its cell's log-odds by
/// `logit(hit_probability)`, each cell it passes lowers it by `logit(miss_probability)`, and
/// the log-odds are clamped between the logits of the two clamping probabilities, so that a
/// cell can change its mind when the world does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OccupancyParams {
    /// The finest cell's edge [m].
    pub resolution_m: f64,
    /// Probability that a cell holding a ray's end is occupied.
    pub hit_probability: f64,
    /// Probability that a cell a ray passes through is occupied.
    pub miss_probability: f64,
    /// Lower clamp of a cell's probability.
    pub clamp_min_probability: f64,
    /// Upper clamp of a cell's probability.
    pub clamp_max_probability: f64,
    /// A cell above this probability is occupied, at or below it free.
    pub occupied_probability: f64,
}

impl Default for OccupancyParams {
    fn default() -> Self {
        Self {
            resolution_m: 0.1,
            hit_probability: 0.7,
            miss_probability: 0.4,
            clamp_min_probability: 0.1192,
            clamp_max_probability: 0.971,
            occupied_probability: 0.5,
        }
    }
}

/// Every bounded field: a resolution from a millimetre (the 16-level tree then spans 65 m)
/// to 10 m; probabilities strictly inside (0, 1), on their side of one half.
const FIELDS: &[Field<OccupancyParams>] = &[
    field("resolution_m", 0.001, 10.0, |p| Some(p.resolution_m)),
    field("hit_probability", 0.5001, 0.9999, |p| {
        Some(p.hit_probability)
    }),
    field("miss_probability", 0.0001, 0.4999, |p| {
        Some(p.miss_probability)
    }),
    field("clamp_min_probability", 0.0001, 0.4999, |p| {
        Some(p.clamp_min_probability)
    }),
    field("clamp_max_probability", 0.5001, 0.9999, |p| {
        Some(p.clamp_max_probability)
    }),
    field("occupied_probability", 0.0001, 0.9999, |p| {
        Some(p.occupied_probability)
    }),
];

impl OccupancyParams {
    /// Check every field against its bound, naming it by `section.field`.
    pub fn validate(&self, section: &str) -> Result<(), ParamError> {
        check_fields(section, FIELDS, self)
    }

    /// The model in log-odds, as the tree applies it.
    pub fn log_odds(&self) -> LogOddsModel {
        LogOddsModel {
            hit: logit(self.hit_probability),
            miss: logit(self.miss_probability),
            clamp_min: logit(self.clamp_min_probability),
            clamp_max: logit(self.clamp_max_probability),
            occupied: logit(self.occupied_probability),
        }
    }
}

/// [`OccupancyParams`] in log-odds (single precision, as OctoMap keeps its nodes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogOddsModel {
    /// Added at a ray's end.
    pub hit: f32,
    /// Added along a ray (negative).
    pub miss: f32,
    /// Lower clamp.
    pub clamp_min: f32,
    /// Upper clamp.
    pub clamp_max: f32,
    /// Occupied above this.
    pub occupied: f32,
}

/// `ln(p / (1 - p))`.
pub fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_octomaps_and_bounds_name_the_field() {
        let m = OccupancyParams::default().log_odds();
        assert!((m.hit - 0.8473).abs() < 1e-3 && (m.miss + 0.4055).abs() < 1e-3);
        assert!((m.clamp_min + 2.0).abs() < 1e-3 && (m.clamp_max - 3.511).abs() < 1e-3);
        let bad = OccupancyParams {
            hit_probability: 0.3,
            ..OccupancyParams::default()
        };
        let e = bad.validate("evaluate.octree").unwrap_err().to_string();
        assert!(e.contains("evaluate.octree.hit_probability"), "{e}");
    }
}
