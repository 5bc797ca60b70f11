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
