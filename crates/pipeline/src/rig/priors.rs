//! Priors from the recordings' `/tf_static`.

use super::inputs::Lidar;
use super::pairs::Priors;
use super::LidarSource;
use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use crate::recording::{frame_of, static_transforms};
use lidarcal_handeye::Prior;
use std::path::PathBuf;

/// The priors of every pair from the recordings' `/tf_static`: for lidars given as bag
/// topics, the transform between their messages' frames, when a recording's static
/// transforms connect them. They hold what the motion cannot determine (and nothing else).
pub(crate) fn tf_priors(
    lidars: &[Lidar<'_>],
    diagnostics: &mut Diagnostics,
) -> Result<Priors, PipelineError> {
    let n = lidars.len();
    let mut frames: Vec<Option<String>> = vec![None; n];
    let mut trees = Vec::new();
    for (k, l) in lidars.iter().enumerate() {
        if let LidarSource::Recording { path, topic, .. } = &l.source {
            frames[k] = frame_of(path, topic)?;
            if !trees.iter().any(|(p, _): &(PathBuf, _)| p == path) {
                if let Some(t) = static_transforms(path)? {
                    trees.push((path.clone(), t));
                }
            }
        }
    }
    let mut out = vec![vec![None; n]; n];
    for i in 0..n {
        for j in 0..n {
            let (Some(fi), Some(fj)) = (&frames[i], &frames[j]) else {
                continue;
            };
            if i == j {
                continue;
            }
            if let Some((origin, pose)) = trees
                .iter()
                .find_map(|(_, t)| t.lookup(fi, fj).map(|p| (t.origin.clone(), p)))
            {
                if i < j {
                    let kind = Kind::StaticTransformPrior {
                        child: lidars[j].name.clone(),
                        parent: lidars[i].name.clone(),
                        from: fi.clone(),
                        to: fj.clone(),
                        origin: origin.clone(),
                    };
                    diagnostics.push(1, kind);
                }
                out[i][j] = Some(Prior {
                    a_from_b: pose,
                    covariance: None,
                });
            }
        }
    }
    Ok(out)
}
