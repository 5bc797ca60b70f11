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
use lidarcal_core::params::{Bound, Field};
use lidarcal_handeye::HandEyeParams;
use lidarcal_odometry::Fitted;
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
    /// The consistency check of `evaluate`.
    pub evaluate: lidarcal_evaluate::EvaluateParams,
    /// The extrinsic over sliding windows, and the test for a change of the mount.
    pub window: crate::window_params::WindowParams,
}

/// The section names of [`Config`].
pub const SECTIONS: [&str; 8] = [
    "odometry",
    "association",
    "time",
    "pairs",
    "handeye",
    "refine",
    "evaluate",
    "window",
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
        self.evaluate.validate()?;
        self.window.validate()?;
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

    /// Every bounded number of the tree: its path (`handeye.consensus.hypotheses`) and
    /// range, as each stage's `validate` checks it.
    pub fn bounds() -> Vec<(String, Bound)> {
        fn of<T>(section: &str, fields: &[Field<T>]) -> Vec<(String, Bound)> {
            fields
                .iter()
                .map(|f| (format!("{section}.{}", f.bound.field), f.bound))
                .collect()
        }
        [
            of(
                lidarcal_odometry::params::SECTION,
                lidarcal_odometry::params::BOUNDS,
            ),
            of(AssociationParams::SECTION, AssociationParams::BOUNDS),
            of(TimeParams::SECTION, TimeParams::BOUNDS),
            of(PairParams::SECTION, PairParams::BOUNDS),
            of(HandEyeParams::SECTION, HandEyeParams::BOUNDS),
            of("refine", lidarcal_refine::params::BOUNDS),
            of("evaluate", lidarcal_evaluate::params::FIELDS),
            of(
                crate::window_params::WindowParams::SECTION,
                crate::window_params::WindowParams::BOUNDS,
            ),
        ]
        .concat()
    }

    /// The tree as TOML, each bounded key followed by its range as a comment
    /// (`--print-config`; the comments read back as comments).
    pub fn annotated_toml(&self) -> Result<String, PipelineError> {
        let text = toml::to_string(self)
            .map_err(|e| PipelineError::Input(format!("cannot write the config: {e}")))?;
        let bounds = Self::bounds();
        let mut section = String::new();
        let mut out = String::from(
            "# lidarcal's config tree with its defaults; each number's range follows it (min ..= max)\n",
        );
        let mut seen: Vec<String> = Vec::new();
        // Optional keys unset by default are not in the text: state them as comments at the
        // end of their section.
        let unset = |section: &str, seen: &[String], out: &mut String| {
            for (path, b) in &bounds {
                let Some(key) = path.strip_prefix(&format!("{section}.")) else {
                    continue;
                };
                let table = format!("[{path}]");
                if !key.contains('.')
                    && !seen.iter().any(|s| s == path)
                    && !text.lines().any(|l| l == table)
                {
                    out.push_str(&format!("# {key} = (unset by default)  # {b}\n"));
                }
            }
        };
        for line in text.lines() {
            if let Some(header) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                unset(&section, &seen, &mut out);
                section = header.to_string();
                out.push_str(line);
                // A bounded value written as a table (the kernel: `[handeye.kernel]`).
                if let Some((_, b)) = bounds.iter().find(|(p, _)| *p == section) {
                    out.push_str(&format!("  # {b}"));
                }
            } else if let Some((key, _)) = line.split_once(" = ") {
                let path = format!("{section}.{}", key.trim());
                out.push_str(line);
                if let Some((_, b)) = bounds.iter().find(|(p, _)| *p == path) {
                    out.push_str(&format!("  # {b}"));
                }
                seen.push(path);
            } else {
                out.push_str(line);
            }
            out.push('\n');
        }
        unset(&section, &seen, &mut out);
        Ok(out)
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
            config.odometry.given = Fitted::among(odometry.keys());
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
        params.given = Fitted::among(table.keys());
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
        assert_eq!(back.odometry.given, Fitted::ALL.to_vec());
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

    /// Every bound is enforced: its key set just outside it is refused by name, at its
    /// ends taken; and `--print-config` states it.
    #[test]
    fn every_bound_is_checked_and_printed() {
        let printed = Config::default().annotated_toml().unwrap();
        // The annotated tree reads back as the default.
        let mut back = Config::parse(Path::new("p.toml"), &printed).unwrap();
        back.odometry.given.clear();
        assert_eq!(back, Config::default());
        let bounds = Config::bounds();
        assert!(bounds.len() > 50, "{}", bounds.len());
        for (path, b) in &bounds {
            let (section, key) = path.rsplit_once('.').unwrap();
            let is_count = b.min.fract() == 0.0 && b.max.fract() == 0.0 && b.max > 1.0;
            let text = |v: f64| {
                let value = if is_count && v >= 0.0 && v.fract() == 0.0 {
                    format!("{}", v as u64)
                } else {
                    format!("{v:?}")
                };
                format!("[{section}]\n{key} = {value}\n")
            };
            let outside = [b.max * 2.0 + 1.0, b.min - 1.0];
            for v in outside {
                if v < 0.0 && is_count {
                    continue;
                }
                let e = match Config::parse(Path::new("x.toml"), &text(v)) {
                    Ok(_) => panic!("{path} = {v} was taken (bound {b})"),
                    Err(e) => e.to_string(),
                };
                assert!(e.contains(key.rsplit('.').next().unwrap()), "{path}: {e}");
            }
            assert!(
                printed.lines().any(|l| {
                    let leaf = key.rsplit('.').next().unwrap();
                    (l.starts_with(&format!("{leaf} = "))
                        || l.starts_with(&format!("# {leaf} = "))
                        || l.starts_with(&format!("[{path}]")))
                        && l.ends_with(&format!("# {b}"))
                }),
                "{path} ({b}) not stated in --print-config"
            );
        }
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
        assert_eq!(given.given, vec![Fitted::MapVoxel], "what the fit keeps");
        assert_eq!(
            Config::read_odometry(&flat).unwrap().given,
            vec![Fitted::MapVoxel]
        );
        std::fs::write(&flat, "scan_voxel_m = -1.0\n").unwrap();
        let e = Config::read_odometry(&flat).unwrap_err();
        assert!(e.to_string().contains("scan_voxel_m: must be"), "{e}");
    }
}
