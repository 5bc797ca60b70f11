//! The mount over time in `results.json` (`windows`) and in `windows.csv`.

use super::{span_json, MountHistory, Windows};
use lidarcal_core::result::SpanEstimateJson;
use serde::{Deserialize, Serialize};

/// `results.json`'s `windows`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowsJson {
    /// Each window's length [s] ...
    #[serde(deserialize_with = "nan_if_null")]
    pub length_s: f64,
    /// ... how far apart they start [s] ...
    #[serde(deserialize_with = "nan_if_null")]
    pub step_s: f64,
    /// ... and whether the length was chosen from the data (`window.length_s = "auto"`).
    pub auto: bool,
    /// Each lidar but the reference.
    pub lidars: Vec<LidarWindowsJson>,
}

/// One lidar's windows and change test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LidarWindowsJson {
    /// The lidar.
    pub lidar: String,
    /// Its windows, in time order.
    pub windows: Vec<SpanEstimateJson>,
    /// The test of one mount against a change (absent: too little evidence).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test: Option<MountTestJson>,
    /// Whether the mount changed (the result's `mount_change` says when and how).
    pub changed: bool,
}

/// The change test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MountTestJson {
    /// The largest statistic over the split times (a chi-square at one split, scaled) ...
    pub statistic: f64,
    /// ... its threshold: the null's quantile at `1 - window.false_alarm`, the look-elsewhere
    /// effect of every split time in it ...
    pub threshold: f64,
    /// ... the chance of so large a statistic under one mount ...
    pub p_value: f64,
    /// ... where it is largest [s].
    pub at_s: f64,
    /// The split times tested [s].
    pub tested_s: [f64; 2],
    /// The factor the stated variances were raised by (the windows' scatter).
    pub scale: f64,
    /// The change times the smallest steps below hold for [s] (the middle half).
    pub detectable_within_s: [f64; 2],
    /// The smallest step the test finds at those times, along x y z of the parent [m]
    /// (null: an axis the recording does not determine) ...
    pub detectable_translation_m: [Option<f64>; 3],
    /// ... and about x y z of the parent [deg].
    pub detectable_rotation_deg: [Option<f64>; 3],
    /// The clock offset's test (absent where the offset is not determined).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<OffsetTestJson>,
}

/// The clock offset's test of a change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffsetTestJson {
    /// Statistic.
    pub statistic: f64,
    /// Threshold.
    pub threshold: f64,
    /// p-value.
    pub p_value: f64,
    /// The smallest step it finds [s].
    pub detectable_s: f64,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl WindowsJson {
    /// From the stage's output.
    pub fn of(w: &Windows) -> Self {
        Self {
            length_s: w.length_s,
            step_s: w.step_s,
            auto: w.auto,
            lidars: w.lidars.iter().map(lidar_json).collect(),
        }
    }
}

fn lidar_json(h: &MountHistory) -> LidarWindowsJson {
    LidarWindowsJson {
        lidar: h.lidar.clone(),
        windows: h.windows.iter().map(span_json).collect(),
        test: h.test.as_ref().map(|t| MountTestJson {
            statistic: t.statistic,
            threshold: t.threshold,
            p_value: t.p_value,
            at_s: t.at_s,
            tested_s: [t.tested_s.0, t.tested_s.1],
            scale: t.scale2,
            detectable_within_s: [t.detectable_within_s.0, t.detectable_within_s.1],
            detectable_translation_m: [0, 1, 2].map(|i| finite(t.detectable[i])),
            detectable_rotation_deg: [3, 4, 5].map(|i| finite(t.detectable[i].to_degrees())),
            offset: t.offset.map(
                |(statistic, threshold, p_value, detectable_s)| OffsetTestJson {
                    statistic,
                    threshold,
                    p_value,
                    detectable_s,
                },
            ),
        }),
        changed: h.change.is_some(),
    }
}

/// `windows.csv`: one row a window and lidar.
pub fn windows_csv(w: &WindowsJson) -> String {
    let mut out = String::from("lidar,start_s,end_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg,offset_ms,std_x_m,std_y_m,std_z_m,std_rx_deg,std_ry_deg,std_rz_deg,std_offset_ms,pairs,keyframes\n");
    for l in &w.lidars {
        for s in &l.windows {
            let [x, y, z] = s.translation_m;
            let [r, p, yaw] = s.rotation_rpy_deg;
            let d = &s.std;
            out.push_str(&format!(
                "{},{:.3},{:.3},{x:.6},{y:.6},{z:.6},{r:.5},{p:.5},{yaw:.5},{:.4},{:.6},{:.6},{:.6},{:.5},{:.5},{:.5},{:.4},{},{}\n",
                l.lidar,
                s.start_s,
                s.end_s,
                s.time_offset_s * 1e3,
                d[0],
                d[1],
                d[2],
                d[3],
                d[4],
                d[5],
                d[6] * 1e3,
                s.pairs,
                s.keyframes
            ));
        }
    }
    out
}

/// A number written as `null` (JSON's only way to write NaN: no window length could be chosen)
/// read back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}
