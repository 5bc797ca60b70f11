//! `lidarcal report DIR`: the report of a finished run folder (`calibrate`, `snapshot`,
//! `evaluate` or `demo`), written into it as `report.html` (one self-contained page that
//! opens from disk).

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `lidarcal report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The output folder of `lidarcal calibrate`, `snapshot`, `evaluate` or `demo`.
    pub dir: PathBuf,
}

/// Write the report.
pub fn run(args: &ReportArgs) -> Result<()> {
    let path = lidarcal_pipeline::report::rewrite(&args.dir)?;
    println!("report: {}", path.display());
    Ok(())
}

/// Draw the merged map's pictures of the run being written into `folder` (its scans read
/// again, placed by its results) and write them into `pictures/`; a failure is a warning (the
/// report then says the pictures are missing and why). Runs from trajectories alone have no
/// scans to draw and are skipped.
pub fn pictures_for(
    folder: &mut lidarcal_pipeline::output::OutputFolder,
    from_scans: bool,
    progress: &mut dyn lidarcal_pipeline::Progress,
) {
    if !from_scans {
        return;
    }
    let drawn = lidarcal_pipeline::evaluate::draw_pictures(folder.dir(), progress)
        .and_then(|p| p.write(folder));
    if let Err(e) = drawn {
        eprintln!("warning: the merged map's pictures could not be drawn ({e}); `lidarcal evaluate --run {}` draws them", folder.dir().display());
    }
}

/// Write the report of the run being written into `folder`; a failure is a warning (the
/// run's results are written already and stand without it). Returns its path.
pub fn write_for(folder: &mut lidarcal_pipeline::output::OutputFolder) -> Option<PathBuf> {
    match lidarcal_pipeline::report::write_run_report(folder) {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!(
                "warning: the report could not be written ({e}); the results are written; `lidarcal report {}` tries again",
                folder.dir().display()
            );
            None
        }
    }
}
