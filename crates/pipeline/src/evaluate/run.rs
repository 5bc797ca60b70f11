//! A run folder as `evaluate` reads it: `results.json` (calibrate) or `snapshot.json`
//! (snapshot), each lidar's input on record (a path that has moved overridden), the run's
//! estimates, its trajectories and its config.

use crate::config::Config;
use crate::error::PipelineError;
use crate::export::{InputJson, RigResults, SnapshotJson};
use crate::recording::StampSource;
use crate::rig::LidarSource;
use crate::snapshot::SnapshotScan;
use lidarcal_core::{CalibrationResult, Trajectory};
use std::path::{Path, PathBuf};

/// Which command made the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunKind {
    /// `lidarcal calibrate`: a recording with motion.
    Calibrate,
    /// `lidarcal snapshot`: a parked rig's scenes.
    Snapshot,
}

/// One lidar of the run.
#[derive(Clone, Debug)]
pub(crate) struct RunLidar {
    pub(crate) name: String,
    /// Its scans (calibrate).
    pub(crate) source: Option<LidarSource>,
    /// The frame names a candidate may give it: its recording's frame id, then its name.
    pub(crate) frames: Vec<String>,
    /// The run's result (`None` for the reference).
    pub(crate) result: Option<CalibrationResult>,
    /// The motion's own estimate against the reference, where the run had one.
    pub(crate) motion: Option<CalibrationResult>,
    /// Its odometry's trajectory (calibrate), on its own clock.
    pub(crate) trajectory: Option<Trajectory>,
}

/// A run folder, read.
pub(crate) struct RunRecord {
    pub(crate) dir: PathBuf,
    pub(crate) kind: RunKind,
    /// The reference first.
    pub(crate) lidars: Vec<RunLidar>,
    pub(crate) config: Config,
    /// A snapshot's scenes: label and every lidar's scan, the reference first.
    pub(crate) scenes: Vec<(String, Vec<SnapshotScan>)>,
}

fn input_error(msg: String) -> PipelineError {
    PipelineError::Input(msg)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, PipelineError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| input_error(format!("{}: cannot be read ({e})", path.display())))?;
    serde_json::from_str(&text).map_err(|e| {
        input_error(format!(
            "{}: not a lidarcal run's file ({e}); give --run a folder `lidarcal calibrate` or `lidarcal snapshot` wrote",
            path.display()
        ))
    })
}

/// The source a record names, its path replaced by `moved` where given.
fn source_of(input: &InputJson, moved: Option<&PathBuf>) -> Result<LidarSource, PipelineError> {
    let path = moved.cloned().unwrap_or_else(|| input.path.clone());
    match input.kind.as_str() {
        "scans" => Ok(LidarSource::Scans(path)),
        "recording" => Ok(LidarSource::Recording {
            path,
            topic: input.topic.clone().unwrap_or_default(),
            stamps: stamps_of(input.stamps.as_deref()),
        }),
        other => Err(input_error(format!(
            "lidar '{}': its input is a {other}, not scans; evaluate needs every lidar's scans (a folder or a recording's topic)",
            input.name
        ))),
    }
}

fn stamps_of(s: Option<&str>) -> StampSource {
    match s {
        Some("receive") => StampSource::Receive,
        _ => StampSource::Header,
    }
}

/// Check that `path` still holds `name`'s input, naming what to do when it moved.
fn check_present(name: &str, path: &Path, run: &Path) -> Result<(), PipelineError> {
    if path.exists() {
        return Ok(());
    }
    Err(input_error(format!(
        "lidar '{name}': the run {} read it from {}, which is not there now; give --lidar {name}=NEWPATH where it is",
        run.display(),
        path.display()
    )))
}

impl RunRecord {
    /// Read the run in `dir`, the inputs of the lidars named in `moved` taken from their new
    /// paths. Every input is checked to be where the record says before any work.
    /// Where the run's result holds for every lidar, on the reference's clock: after the
    /// latest mount change's range (`None`: no mount changed), with the lidar and its change
    /// time.
    pub(crate) fn settled_from(&self) -> Option<(String, f64, f64)> {
        self.lidars
            .iter()
            .filter_map(|l| {
                let c = l.result.as_ref()?.mount_change.as_ref()?;
                Some((l.name.clone(), c.at_s, c.at_range_s[1]))
            })
            .max_by(|a, b| a.2.total_cmp(&b.2))
    }

    pub(crate) fn read(dir: &Path, moved: &[(String, PathBuf)]) -> Result<Self, PipelineError> {
        let results = dir.join("results.json");
        let snapshot = dir.join("snapshot.json");
        let record = if results.is_file() {
            Self::calibrate(dir, read_json(&results)?, moved)?
        } else if snapshot.is_file() {
            Self::snapshot(dir, read_json(&snapshot)?, moved)?
        } else {
            return Err(input_error(format!(
                "--run {}: holds neither results.json (lidarcal calibrate) nor snapshot.json (lidarcal snapshot)",
                dir.display()
            )));
        };
        for (name, _) in moved {
            if !record.lidars.iter().any(|l| &l.name == name) {
                return Err(input_error(format!(
                    "--lidar {name}=...: the run has no lidar '{name}' (it has {})",
                    record.names().join(", ")
                )));
            }
        }
        Ok(record)
    }

    /// Every lidar's name, the reference first.
    pub(crate) fn names(&self) -> Vec<String> {
        self.lidars.iter().map(|l| l.name.clone()).collect()
    }

    /// The run's config as `evaluate` uses it (its odometry's range filter and deskewing):
    /// its own `[evaluate]` section left out, since the evaluation's parameters are this
    /// command's, not the run's.
    fn config_of(toml: Option<&str>, file: &Path) -> Result<Config, PipelineError> {
        let Some(t) = toml else {
            return Ok(Config::default());
        };
        let mut table: toml::Table = toml::from_str(t).map_err(|e| PipelineError::Config {
            path: file.to_path_buf(),
            what: "config",
            message: e.to_string(),
        })?;
        table.remove("evaluate");
        Config::parse(file, &toml::to_string(&table).unwrap_or_default())
    }

    fn calibrate(
        dir: &Path,
        r: RigResults,
        moved: &[(String, PathBuf)],
    ) -> Result<Self, PipelineError> {
        let inputs = r.inputs.as_ref().ok_or_else(|| {
            input_error(format!(
                "{}: has no record of its inputs (a run of an older lidarcal); calibrate again to evaluate it",
                dir.join("results.json").display()
            ))
        })?;
        let mut lidars = Vec::new();
        for name in &r.lidars {
            let input = inputs
                .lidars
                .iter()
                .find(|i| &i.name == name)
                .ok_or_else(|| {
                    input_error(format!(
                        "{}: lidar '{name}' has no input on record",
                        dir.join("results.json").display()
                    ))
                })?;
            let new = moved.iter().find(|(n, _)| n == name).map(|(_, p)| p);
            let source = source_of(input, new)?;
            let path = source.paths()[0].clone();
            check_present(name, &path, dir)?;
            let mut frames = Vec::new();
            if let LidarSource::Recording { path, topic, .. } = &source {
                if let Some(f) = crate::recording::frame_of(path, topic)? {
                    frames.push(f);
                }
            }
            frames.push(name.clone());
            let tum = dir.join(format!("{name}.tum"));
            let (trajectory, _) = lidarcal_io::read_trajectory(&tum, None, None)?;
            let parent = &r.reference;
            lidars.push(RunLidar {
                name: name.clone(),
                source: Some(source),
                frames,
                result: r.results.iter().find(|x| &x.child_frame == name).cloned(),
                motion: r
                    .pairwise
                    .iter()
                    .find(|x| &x.child_frame == name && &x.parent_frame == parent)
                    .cloned(),
                trajectory: Some(trajectory),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            kind: RunKind::Calibrate,
            lidars,
            config: Self::config_of(Some(&inputs.config_toml), &dir.join("results.json"))?,
            scenes: Vec::new(),
        })
    }

    fn snapshot(
        dir: &Path,
        s: SnapshotJson,
        moved: &[(String, PathBuf)],
    ) -> Result<Self, PipelineError> {
        let inputs = s.inputs.as_ref().ok_or_else(|| {
            input_error(format!(
                "{}: has no record of its inputs (a run of an older lidarcal); run snapshot again to evaluate it",
                dir.join("snapshot.json").display()
            ))
        })?;
        let mut scenes = Vec::new();
        for (label, scans) in &inputs.scenes {
            let mut out = Vec::new();
            for name in &s.lidars {
                let input = scans.iter().find(|i| &i.name == name).ok_or_else(|| {
                    input_error(format!(
                        "{}: scene '{label}' has no scan of lidar '{name}' on record",
                        dir.join("snapshot.json").display()
                    ))
                })?;
                // A moved folder: the scan's file name in it.
                let path = match moved.iter().find(|(n, _)| n == name) {
                    Some((_, p)) if p.is_dir() => {
                        p.join(input.path.file_name().unwrap_or_default())
                    }
                    Some((_, p)) => p.clone(),
                    None => input.path.clone(),
                };
                check_present(name, &path, dir)?;
                out.push(match input.kind.as_str() {
                    "recording" => SnapshotScan::Topic {
                        path,
                        topic: input.topic.clone().unwrap_or_default(),
                        stamps: stamps_of(input.stamps.as_deref()),
                    },
                    _ => SnapshotScan::File(path),
                });
            }
            scenes.push((label.clone(), out));
        }
        let lidars = s
            .lidars
            .iter()
            .map(|name| RunLidar {
                name: name.clone(),
                source: None,
                frames: vec![name.clone()],
                result: s.results.iter().find(|x| &x.child_frame == name).cloned(),
                motion: None,
                trajectory: None,
            })
            .collect();
        Ok(Self {
            dir: dir.to_path_buf(),
            kind: RunKind::Snapshot,
            lidars,
            config: Self::config_of(Some(&inputs.config_toml), &dir.join("snapshot.json"))?,
            scenes,
        })
    }
}
