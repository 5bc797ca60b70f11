//! `result.json`: the calibration result schema of [`lidarcal_core::result`].

use crate::lines::{invalid, read_text};
use crate::IoError;
use lidarcal_core::CalibrationResult;
use std::path::Path;

/// Write a result as pretty JSON.
pub fn write_result(path: &Path, result: &CalibrationResult) -> Result<(), IoError> {
    let text = serde_json::to_string_pretty(result)
        .map_err(|e| invalid(path, format!("cannot serialise: {e}")))?;
    std::fs::write(path, text + "\n").map_err(|source| IoError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Read a result (e.g. a `--prior`), checking that its pose is usable.
pub fn read_result(path: &Path) -> Result<CalibrationResult, IoError> {
    let text = read_text(path)?;
    let result: CalibrationResult = serde_json::from_str(&text).map_err(|e| IoError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        message: format!("{e}: expected a result.json"),
    })?;
    let [x, y, z, w] = result.rotation_xyzw;
    let n = (x * x + y * y + z * z + w * w).sqrt();
    if !n.is_finite()
        || (n - 1.0).abs() > 0.01
        || result.translation_m.iter().any(|v| !v.is_finite())
    {
        return Err(invalid(path, format!("rotation_xyzw has norm {n:.4} or translation is not finite: expected a unit quaternion and a finite translation")));
    }
    Ok(result)
}

/// A pose prior: the pose of any `result.json`-like file with at least `translation_m` and
/// `rotation_xyzw` (other keys ignored), and its `covariance` (6x6, the result schema's)
/// when present.
#[derive(Clone, Debug, PartialEq)]
pub struct PosePrior {
    /// `parent_from_child`.
    pub parent_from_child: lidarcal_core::Pose,
    /// The covariance, when the file has one.
    pub covariance: Option<lidarcal_core::Mat6>,
}

/// Read a pose prior (see [`PosePrior`]).
pub fn read_pose_prior(path: &Path) -> Result<PosePrior, IoError> {
    #[derive(serde::Deserialize)]
    struct Subset {
        translation_m: [f64; 3],
        rotation_xyzw: [f64; 4],
        #[serde(default)]
        covariance: Option<[[f64; 6]; 6]>,
    }
    let text = read_text(path)?;
    let s: Subset = serde_json::from_str(&text).map_err(|e| IoError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        message: format!(
            "{e}: a prior needs at least translation_m [x, y, z] and rotation_xyzw [x, y, z, w] (a covariance is optional)"
        ),
    })?;
    let mut r = CalibrationResult::new("", "", &lidarcal_core::Pose::identity(), "");
    r.translation_m = s.translation_m;
    r.rotation_xyzw = s.rotation_xyzw;
    let [x, y, z, w] = s.rotation_xyzw;
    let n = (x * x + y * y + z * z + w * w).sqrt();
    let pose = r.parent_from_child().filter(|_| (n - 1.0).abs() <= 0.01);
    let Some(parent_from_child) = pose else {
        return Err(invalid(path, format!("rotation_xyzw has norm {n:.4} or translation is not finite: expected a unit quaternion and a finite translation")));
    };
    let covariance = s
        .covariance
        .map(|c| lidarcal_core::Mat6::from_fn(|i, j| c[i][j]))
        .filter(|c| c.iter().all(|v| v.is_finite()));
    Ok(PosePrior {
        parent_from_child,
        covariance,
    })
}
