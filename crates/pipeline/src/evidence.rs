//! What a person looks at to believe a result, kept in `results.json` for the report: per
//! lidar against the reference, the angular speeds' correlation over the lags about the
//! offset found (the curve the clock's coarse offset is the peak of), and the motion pairs'
//! hand-eye residuals over time at the pair's estimate.

use crate::config::Config;
use crate::rig::RigCalibration;
use lidarcal_handeye::residual::{residual, PairData, XData};
use serde::{Deserialize, Serialize};

/// The curve spans the offset found +- this [s].
pub const CURVE_HALF_WIDTH_S: f64 = 2.0;

/// At most this many residuals are kept a lidar (evenly thinned beyond).
pub const MAX_RESIDUALS: usize = 3000;

/// One lidar's evidence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvidenceJson {
    /// The lidar (the child of its result).
    pub lidar: String,
    /// The reference.
    pub parent: String,
    /// The angular speeds' correlation about the offset found (absent where the lidar's
    /// motion could not be correlated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correlation: Option<CurveJson>,
    /// The motion pairs' residuals at the pair's hand-eye estimate.
    pub residuals: ResidualsJson,
}

/// The correlation curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveJson {
    /// Offsets [s], ascending.
    pub offset_s: Vec<f64>,
    /// Normalised correlation at each.
    pub correlation: Vec<f64>,
    /// The clock offset of the result [s].
    pub result_s: f64,
}

/// The residuals, one entry a motion pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResidualsJson {
    /// Each pair's middle time on the reference's clock [s].
    pub t_s: Vec<f64>,
    /// Rotation residual [deg].
    pub rotation_deg: Vec<f64>,
    /// Translation residual [mm].
    pub translation_mm: Vec<f64>,
}

/// Every lidar's evidence against the reference.
pub fn evidence(rig: &RigCalibration, config: &Config) -> Vec<EvidenceJson> {
    rig.results
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let j = k + 1;
            let pair = rig.pairwise.iter().find(|p| p.i == 0 && p.j == j);
            let search = lidarcal_sync::OffsetSearch {
                assumed_s: r.time_offset_s,
                max_offset_s: Some(CURVE_HALF_WIDTH_S),
                min_overlap_fraction: config.time.min_overlap_fraction,
            };
            let correlation = lidarcal_sync::correlation_curve(
                &rig.tracks[0].trajectory,
                &rig.tracks[j].trajectory,
                &search,
            )
            .ok()
            .filter(|c| !c.is_empty())
            .map(|c| CurveJson {
                offset_s: c.iter().map(|p| p.0).collect(),
                correlation: c.iter().map(|p| p.1).collect(),
                result_s: r.time_offset_s,
            });
            EvidenceJson {
                lidar: r.child_frame.clone(),
                parent: r.parent_frame.clone(),
                correlation,
                residuals: pair.map_or_else(ResidualsJson::empty, |p| {
                    residuals(
                        &p.calibration.motion_pairs,
                        &p.calibration.solution.a_from_b,
                    )
                }),
            }
        })
        .collect()
}

impl ResidualsJson {
    fn empty() -> Self {
        Self {
            t_s: Vec::new(),
            rotation_deg: Vec::new(),
            translation_mm: Vec::new(),
        }
    }
}

fn residuals(pairs: &[lidarcal_core::MotionPair], a_from_b: &lidarcal_core::Pose) -> ResidualsJson {
    let x = XData::new(a_from_b);
    let every = pairs.len().div_ceil(MAX_RESIDUALS).max(1);
    let mut out = ResidualsJson::empty();
    for p in pairs.iter().step_by(every) {
        let r = residual(&PairData::new(p), &x);
        out.t_s.push(0.5 * (p.t0_s + p.t1_s));
        out.rotation_deg
            .push(r.fixed_rows::<3>(3).norm().to_degrees());
        out.translation_mm.push(1e3 * r.fixed_rows::<3>(0).norm());
    }
    out
}
