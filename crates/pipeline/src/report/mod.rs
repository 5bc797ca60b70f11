//! `report.html`: one self-contained page a person reads to judge a calibration. It is made
//! from a run folder's files alone (`results.json` or `snapshot.json`, and `evaluation.json`
//! with its pictures where `evaluate` ran), so that `calibrate`, `snapshot`, `evaluate` and
//! `lidarcal report DIR` write the same page from the same evidence:
//!
//! * the answer: each extrinsic and clock with its 1-sigma, and a verdict in words per
//!   component (`verdict`);
//! * the evidence: the merged map's pictures, the evaluate table and sensitivity curves, the
//!   extrinsic over time, the clock's correlation curve and offset over the windows, the motion
//!   pairs' residuals, the loop-consistency table (`evidence`);
//! * what would help: the information over the recording and the motion that would raise the
//!   weakest component (`answer`);
//! * the warnings, the inputs, the config, the version and the command.
//!
//! The drawing (HTML, SVG, PNG) is `lidarcal-report`'s.

mod answer;
mod evidence;
pub mod verdict;

use crate::error::PipelineError;
use crate::evaluate::{EvaluationJson, PictureJson};
use crate::export::{RigResults, SnapshotJson};
use crate::output::OutputFolder;
use std::path::{Path, PathBuf};

/// The report's file name.
pub const REPORT: &str = "report.html";

/// An evaluation and its pictures (each with its PNG's bytes).
pub type EvaluationWithPictures = (EvaluationJson, Vec<(PictureJson, Vec<u8>)>);

/// What the report is made from.
#[derive(Clone, Debug)]
pub struct ReportSources {
    /// The command whose folder it is (`calibrate`, `snapshot`, `evaluate`, `demo`).
    pub made_by: String,
    /// The run folder the results came from.
    pub run: PathBuf,
    /// A calibration's results.
    pub rig: Option<RigResults>,
    /// A snapshot's results.
    pub snapshot: Option<SnapshotJson>,
    /// An evaluation, with its pictures (file entry and PNG bytes).
    pub evaluation: Option<EvaluationWithPictures>,
    /// The run's own pictures, where no evaluation drew them (`pictures/`).
    pub pictures: Vec<(PictureJson, Vec<u8>)>,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, PipelineError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| PipelineError::Input(format!("{}: cannot read: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| {
        PipelineError::Input(format!(
            "{}: not a file lidarcal wrote ({e}); the report needs the folder of a calibrate, snapshot or evaluate run",
            path.display()
        ))
    })
}

/// An evaluation's JSON and its pictures from `dir` (a picture whose file is missing is left
/// out).
fn read_evaluation(dir: &Path) -> Result<EvaluationWithPictures, PipelineError> {
    let e: EvaluationJson = read_json(&dir.join("evaluation.json"))?;
    let pictures = e
        .pictures
        .iter()
        .filter_map(|p| Some((p.clone(), std::fs::read(dir.join(&p.file)).ok()?)))
        .collect();
    Ok((e, pictures))
}

/// The run folder an evaluation names: as written (an absolute path, or relative to where
/// `evaluate` ran), else relative to the evaluation's folder or the folder beside it.
fn run_folder(named: &Path, evaluation: &Path) -> PathBuf {
    let holds = |d: &Path| d.join("results.json").is_file() || d.join("snapshot.json").is_file();
    [
        Some(named.to_path_buf()),
        Some(evaluation.join(named)),
        evaluation.parent().map(|p| p.join(named)),
    ]
    .into_iter()
    .flatten()
    .find(|d| holds(d))
    .unwrap_or_else(|| named.to_path_buf())
}

impl ReportSources {
    /// The sources a folder holds: a calibrate or snapshot folder (with its `evaluation/`
    /// where the demo or a user put one there), or an evaluate folder (whose run folder is read
    /// where `evaluation.json` says it is).
    pub fn read(dir: &Path) -> Result<Self, PipelineError> {
        let manifest = dir.join(crate::output::MANIFEST);
        let made_by = std::fs::read_to_string(&manifest)
            .ok()
            .and_then(|t| serde_json::from_str::<crate::output::Manifest>(&t).ok())
            .map(|m| m.command)
            .unwrap_or_default();
        let (evaluation, run) = if dir.join("evaluation.json").is_file() {
            let e = read_evaluation(dir)?;
            let run = run_folder(&e.0.run, dir);
            (Some(e), run)
        } else if dir.join("evaluation").join("evaluation.json").is_file() {
            (
                Some(read_evaluation(&dir.join("evaluation"))?),
                dir.to_path_buf(),
            )
        } else {
            (None, dir.to_path_buf())
        };
        let rig = run
            .join("results.json")
            .is_file()
            .then(|| read_json::<RigResults>(&run.join("results.json")))
            .transpose()?;
        let snapshot = run
            .join("snapshot.json")
            .is_file()
            .then(|| read_json::<SnapshotJson>(&run.join("snapshot.json")))
            .transpose()?;
        let own = dir.join(crate::evaluate::PICTURES);
        let pictures = match std::fs::read_to_string(own.join("pictures.json")) {
            Ok(text) if evaluation.is_none() => serde_json::from_str::<Vec<PictureJson>>(&text)
                .map_err(|e| {
                    PipelineError::Input(format!(
                        "{}: not a list lidarcal wrote ({e})",
                        own.join("pictures.json").display()
                    ))
                })?
                .into_iter()
                .filter_map(|p| {
                    let png = std::fs::read(own.join(&p.file)).ok()?;
                    Some((p, png))
                })
                .collect(),
            _ => Vec::new(),
        };
        if rig.is_none() && snapshot.is_none() {
            return Err(PipelineError::Input(format!(
                "{}: holds no results.json, snapshot.json or evaluation.json; give the output folder of lidarcal calibrate, snapshot or evaluate",
                dir.display()
            )));
        }
        Ok(Self {
            made_by,
            run,
            rig,
            snapshot,
            evaluation,
            pictures,
        })
    }
}

/// The page.
pub fn html(s: &ReportSources) -> Result<String, PipelineError> {
    let mut page = lidarcal_report::html::Page {
        title: "lidarcal report".into(),
        lead: answer::lead(s),
        sections: Vec::new(),
    };
    answer::answer(&mut page, s);
    evidence::sections(&mut page, s).map_err(|e| PipelineError::Input(format!("report: {e}")))?;
    answer::what_would_help(&mut page, s)
        .map_err(|e| PipelineError::Input(format!("report: {e}")))?;
    answer::warnings(&mut page, s);
    answer::inputs(&mut page, s);
    Ok(page.render())
}

/// Write the report into a claimed output folder (a run that is writing its outputs).
pub fn write_into(
    dir: &mut OutputFolder,
    rel: &str,
    s: &ReportSources,
) -> Result<PathBuf, PipelineError> {
    dir.write(rel, html(s)?.as_bytes())
}

/// `lidarcal report DIR`: the report of a finished run folder, written into it (replacing the
/// report an earlier `report` or the run itself wrote, and nothing else).
pub fn rewrite(dir: &Path) -> Result<PathBuf, PipelineError> {
    let sources = ReportSources::read(dir)?;
    let text = html(&sources)?;
    crate::output::replace_listed(dir, REPORT, text.as_bytes())
}

/// The report of the run being written into `dir` (its results already there): read back
/// from its files, as `lidarcal report` would, and written as `report.html`.
pub fn write_run_report(dir: &mut OutputFolder) -> Result<PathBuf, PipelineError> {
    let sources = ReportSources::read(dir.dir())?;
    write_into(dir, REPORT, &sources)
}
