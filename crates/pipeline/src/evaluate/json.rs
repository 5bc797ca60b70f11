//! `evaluation.json` and `sensitivity.csv`.

use lidarcal_evaluate::{Comparison, Curve, Metric, Summary};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// `evaluation.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluationJson {
    /// The run folder evaluated.
    pub run: PathBuf,
    /// The command that made it (`calibrate`, `snapshot`).
    pub made_by: String,
    /// The reference lidar.
    pub reference: String,
    /// Windows (scenes for a snapshot) the metrics were taken over.
    pub windows: usize,
    /// Each window's span [s].
    pub window_s: f64,
    /// Every candidate and where it came from.
    pub candidates: Vec<CandidateJson>,
    /// By lidar (every one but the reference).
    pub lidars: BTreeMap<String, LidarJson>,
    /// The seed's loop-consistency table of the run, by lidar.
    pub loop_consistency: BTreeMap<String, LoopJson>,
    /// The merged map.
    pub map: MapJson,
    /// Every warning, in words.
    pub warnings: Vec<String>,
    /// The pictures of the merged map (PNG files beside this one), for the report.
    #[serde(default)]
    pub pictures: Vec<super::PictureJson>,
}

/// A candidate's name and origin.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateJson {
    /// Its name.
    pub name: String,
    /// Its file, topic, or the run.
    pub origin: String,
}

/// One lidar's evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LidarJson {
    /// Windows where its points and the others' overlap.
    pub windows_used: usize,
    /// By candidate.
    pub candidates: BTreeMap<String, CandidateEvalJson>,
    /// Each candidate against `final`, in words.
    pub verdicts: Vec<String>,
    /// The candidate the sensitivity curves are taken about.
    pub sensitivity_about: String,
    /// By axis (`x` `y` `z` `roll` `pitch` `yaw` `offset`).
    pub sensitivity: BTreeMap<String, AxisJson>,
    /// The curves that are flat, in words.
    pub flat: Vec<String>,
}

/// One candidate's metrics for one lidar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateEvalJson {
    /// By metric name.
    pub metrics: BTreeMap<String, MetricJson>,
    /// Against `final`, by metric name (absent for `final`).
    pub against_final: BTreeMap<String, Comparison>,
}

/// A metric's value over the windows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricJson {
    /// Mean over the windows.
    pub value: f64,
    /// Bootstrap std of the mean.
    pub std: f64,
    /// Lower is more consistent.
    pub lower_is_better: bool,
    /// Windows that gave a value.
    pub windows: usize,
}

impl MetricJson {
    /// From a summary.
    pub fn of(s: &Summary, m: Metric) -> Self {
        Self {
            value: s.value,
            std: s.std,
            lower_is_better: m.lower_is_better(),
            windows: s.windows,
        }
    }
}

/// One axis's sensitivity curves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisJson {
    /// The unit of the offsets (`m`, `deg`, `s`).
    pub unit: String,
    /// The moves from the estimate, negative to positive, 0 included.
    pub offsets: Vec<f64>,
    /// The result's stated standard deviation along the axis (the parent's axes), when the
    /// curves are about `final`.
    pub stated_std: Option<f64>,
    /// By metric name.
    pub metrics: BTreeMap<String, CurveJson>,
}

/// One metric's curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveJson {
    /// The metric at each move (null: too few windows).
    pub values: Vec<Option<f64>>,
    /// Their bootstrap stds.
    pub std: Vec<Option<f64>>,
    /// The confidence that each move scores worse than the estimate (window by window).
    pub worse_than_estimate: Vec<Option<f64>>,
    /// Where the curve is lowest (null for a flat curve).
    pub minimum: Option<f64>,
    /// Its bootstrap standard deviation (the windows resampled).
    pub minimum_std: Option<f64>,
    /// Rises at neither end with 95% confidence.
    pub flat: bool,
}

/// The seed's loop-consistency figures of a lidar.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopJson {
    /// RMS rotation residual of the motion pairs [deg].
    pub rmse_rot_deg: f64,
    /// RMS translation residual [m].
    pub rmse_trans_m: f64,
}

/// The merged map's files and counts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapJson {
    /// The octree's file (OctoMap's `.bt`).
    pub bt: String,
    /// The points, coloured by lidar.
    pub ply: String,
    /// The octree's resolution [m].
    pub resolution_m: f64,
    /// Scans inserted, by lidar.
    pub scans: BTreeMap<String, usize>,
    /// Leaves of the octree.
    pub leaves: u64,
    /// Occupied leaves.
    pub occupied_leaves: u64,
}

/// One axis's curves as `evaluation.json` holds them.
pub fn axis_json(c: &Curve, stated_std: Option<f64>) -> AxisJson {
    let metrics = Metric::ALL
        .iter()
        .zip(&c.metrics)
        .map(|(m, mc)| {
            (
                m.name().to_string(),
                CurveJson {
                    values: mc.values.iter().map(|s| s.map(|s| s.value)).collect(),
                    std: mc.values.iter().map(|s| s.map(|s| s.std)).collect(),
                    worse_than_estimate: mc
                        .against_estimate
                        .iter()
                        .map(|x| {
                            x.map(|x| {
                                if x.difference > 0.0 {
                                    x.confidence
                                } else {
                                    1.0 - x.confidence
                                }
                            })
                        })
                        .collect(),
                    minimum: mc.minimum,
                    minimum_std: mc.minimum_std,
                    flat: mc.flat,
                },
            )
        })
        .collect();
    AxisJson {
        unit: c.axis.unit().into(),
        offsets: c.offsets.clone(),
        stated_std,
        metrics,
    }
}

/// `sensitivity.csv`: one row per lidar, axis, move and metric.
pub fn sensitivity_csv(e: &EvaluationJson) -> String {
    let mut out =
        String::from("lidar,axis,unit,offset,metric,value,std,worse_than_estimate,minimum,flat\n");
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for (lidar, l) in &e.lidars {
        for (axis, a) in &l.sensitivity {
            for (metric, c) in &a.metrics {
                for (i, o) in a.offsets.iter().enumerate() {
                    out.push_str(&format!(
                        "{lidar},{axis},{},{o},{metric},{},{},{},{},{}\n",
                        a.unit,
                        opt(c.values[i]),
                        opt(c.std[i]),
                        opt(c.worse_than_estimate[i]),
                        opt(c.minimum),
                        c.flat
                    ));
                }
            }
        }
    }
    out
}
