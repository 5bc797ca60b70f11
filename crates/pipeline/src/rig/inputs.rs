//! The rig's lidars as the stages read them: names checked, the reference first, and each
//! source's kind (scans or a trajectory) found once, its recording opened once for it.

use super::{LidarInput, MIN_LIDARS};
use crate::error::PipelineError;

/// A lidar of the rig, its source's kind known.
pub(crate) struct Lidar<'a> {
    /// The lidar as given.
    pub input: &'a LidarInput,
    /// The odometry runs over its source (a scan folder, a topic of point clouds).
    pub scans: bool,
}

impl std::ops::Deref for Lidar<'_> {
    type Target = LidarInput;

    fn deref(&self) -> &LidarInput {
        self.input
    }
}

/// Check the names, order the inputs with the reference first, and find each source's kind.
pub(crate) fn ordered<'a>(
    inputs: &'a [LidarInput],
    reference: Option<&str>,
) -> Result<Vec<Lidar<'a>>, PipelineError> {
    if inputs.len() < MIN_LIDARS {
        return Err(PipelineError::Input(format!(
            "calibrate needs at least {MIN_LIDARS} lidars (--lidar NAME=PATH, once per lidar), got {}",
            inputs.len()
        )));
    }
    for (k, l) in inputs.iter().enumerate() {
        lidarcal_core::check_name(&l.name)?;
        if inputs[..k].iter().any(|o| o.name == l.name) {
            return Err(PipelineError::Input(format!(
                "two lidars are named '{}': each --lidar needs its own name",
                l.name
            )));
        }
    }
    let r = match reference {
        None => 0,
        Some(name) => inputs.iter().position(|l| l.name == name).ok_or_else(|| {
            PipelineError::Input(format!(
                "reference '{name}' is not one of the lidars ({})",
                inputs
                    .iter()
                    .map(|l| l.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?,
    };
    let rest = inputs.iter().enumerate().filter(|(k, _)| *k != r);
    std::iter::once(&inputs[r])
        .chain(rest.map(|(_, l)| l))
        .map(|input| {
            let scans = input
                .source
                .reads_scans()
                .map_err(|e| PipelineError::Input(format!("lidar '{}': {e}", input.name)))?;
            Ok(Lidar { input, scans })
        })
        .collect()
}
