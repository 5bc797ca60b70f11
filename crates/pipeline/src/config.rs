//! The one config tree: a section per stage, each section the stage's own `Params` (its
//! defaults, written once in its crate, and its `validate`). A TOML file may give any subset;
//! unknown keys are errors.
//!
//! ```toml
//! [odometry]
//! map_voxel_m = 0.5
//! [association]
//! max_dt_s = 0.001
//! [time]
//! max_offset_s = 0.5
//! [pairs]
//! interval_s = 3.0
//! step_errors = "map"
//! [handeye]
//! method = "mle"
//! [handeye.consensus]
//! seed = 7
//! [refine]
//! keyframe_interval_s = 1.0
//! ```

use crate::error::PipelineError;
use lidarcal_handeye::HandEyeParams;
use lidarcal_odometry::OdometryParams;
use lidarcal_refine::RefineParams;
use lidarcal_sync::{AssociationParams, PairParams, TimeParams};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Every stage's parameters.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Per-lidar odometry.
    pub odometry: OdometryParams,
    /// Association of two trajectories in time.
    pub association: AssociationParams,
    /// Estimating the clock offset of b.
    pub time: TimeParams,
    /// Motion pairs from associated trajectories.
    pub pairs: PairParams,
    /// Hand-eye calibration.
    pub handeye: HandEyeParams,
    /// Map-based refinement of the extrinsics (`calibrate`, scans of both lidars).
    pub refine: RefineParams,
}

/// The section names of [`Config`].
pub const SECTIONS: [&str; 6] = [
    "odometry",
    "association",
    "time",
    "pairs",
    "handeye",
    "refine",
];

impl Config {
    /// Check every section.
    pub fn validate(&self) -> Result<(), PipelineError> {
        self.odometry.validate()?;
        self.association.validate()?;
        self.time.validate()?;
        self.pairs.validate()?;
        self.handeye.validate()?;
        self.refine.validate()?;
        Ok(())
    }

    /// Check the sections a pair calibration uses (association, time, pairs, hand-eye).
    pub fn validate_calibration(&self) -> Result<(), PipelineError> {
        self.association.validate()?;
        self.time.validate()?;
        self.pairs.validate()?;
        self.handeye.validate()?;
        Ok(())
    }

    /// Parse and check a config file's text (`path` for messages).
    pub fn parse(path: &Path, text: &str) -> Result<Self, PipelineError> {
        let error = |e: toml::de::Error| PipelineError::Config {
            path: path.to_path_buf(),
            what: "config",
            message: e.to_string(),
        };
        let mut config: Config = toml::from_str(text).map_err(error)?;
        let table: toml::Table = toml::from_str(text).map_err(error)?;
        if let Some(toml::Value::Table(odometry)) = table.get("odometry") {
            config.odometry.given = odometry.keys().cloned().collect();
        }
        config.validate()?;
        Ok(config)
    }

    /// Read and check a config file.
    pub fn read(path: &Path) -> Result<Self, PipelineError> {
        Self::parse(path, &read_text(path)?)
    }

    /// Read the odometry's parameters from a file that is either a config tree (with an
    /// `[odometry]` section) or, as `lidarcal odometry --config` has always taken, the
    /// odometry section alone (its keys at the top level).
    pub fn read_odometry(path: &Path) -> Result<OdometryParams, PipelineError> {
        let text = read_text(path)?;
        let table: toml::Table = toml::from_str(&text).map_err(|e| PipelineError::Config {
            path: path.to_path_buf(),
            what: "odometry config",
            message: e.to_string(),
        })?;
        if table.keys().any(|k| SECTIONS.contains(&k.as_str())) {
            return Ok(Self::parse(path, &text)?.odometry);
        }
        let mut params: OdometryParams =
            toml::from_str(&text).map_err(|e| PipelineError::Config {
                path: path.to_path_buf(),
                what: "odometry config",
                message: e.to_string(),
            })?;
        params.given = table.keys().cloned().collect();
        params.validate()?;
        Ok(params)
    }
}

fn read_text(path: &Path) -> Result<String, PipelineError> {
    std::fs::read_to_string(path).map_err(|source| {
        lidarcal_io::IoError::Open {
            path: path.to_path_buf(),
            source,
        }
        .into()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_tree_round_trips_and_sections_keep_their_defaults() {
        let d = Config::default();
        d.validate().unwrap();
        let text = toml::to_string(&d).unwrap();
        let mut back = Config::parse(Path::new("x.toml"), &text).unwrap();
        // A file that gives every odometry key fixes them all (none is fitted to the scene).
        assert!(back.odometry.is_given("map_voxel_m") && back.odometry.is_given("fit_to_scene"));
        back.odometry.given.clear();
        assert_eq!(back, d);
        let c = Config::parse(
            Path::new("x.toml"),
            "[pairs]\ninterval_s = 3.0\n[handeye.consensus]\nseed = 2\n",
        )
        .unwrap();
        assert_eq!(
            c.pairs.interval_s,
            lidarcal_sync::PairInterval::Seconds(3.0)
        );
        assert_eq!(c.handeye.consensus.seed, 2);
        assert_eq!(c.odometry, OdometryParams::default());
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors_that_name_them() {
        let e = Config::parse(Path::new("x.toml"), "[odometry]\nvoxel = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("unknown field"), "{e}");
        let e = Config::parse(Path::new("x.toml"), "[pairs]\ninterval_s = -2.0\n").unwrap_err();
        assert!(e.to_string().contains("pairs.interval_s"), "{e}");
    }

    #[test]
    fn the_odometry_reads_a_flat_section_or_a_tree() {
        let dir = tempfile::tempdir().unwrap();
        let flat = dir.path().join("flat.toml");
        std::fs::write(&flat, "map_voxel_m = 0.5\n").unwrap();
        assert_eq!(Config::read_odometry(&flat).unwrap().map_voxel_m, 0.5);
        let tree = dir.path().join("tree.toml");
        std::fs::write(&tree, "[odometry]\nmap_voxel_m = 0.4\n").unwrap();
        let given = Config::read_odometry(&tree).unwrap();
        assert_eq!(given.map_voxel_m, 0.4);
        assert_eq!(
            given.given,
            vec!["map_voxel_m".to_string()],
            "what the fit keeps"
        );
        assert_eq!(
            Config::read_odometry(&flat).unwrap().given,
            vec!["map_voxel_m"]
        );
        std::fs::write(&flat, "scan_voxel_m = -1.0\n").unwrap();
        let e = Config::read_odometry(&flat).unwrap_err();
        assert!(
            e.to_string().contains("scan_voxel_m: must be a positive"),
            "{e}"
        );
    }
}
