//! One module per subcommand: parse arguments, call the pipeline, print.

pub mod calibrate;
pub mod demo;
pub mod handeye;
pub mod info;
pub mod odometry;
pub mod progress;
pub mod simulate;
pub mod snapshot;

/// Print the pipeline's warnings to stderr.
pub fn print_warnings(d: &lidarcal_pipeline::Diagnostics) {
    for w in d.iter() {
        eprintln!("warning: {w}");
    }
}

/// Refuse an output path whose folder does not exist, before any work is done (an hour of
/// odometry should not end in "cannot write").
pub fn check_output(flag: &str, path: &std::path::Path) -> anyhow::Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => std::path::Path::new("."),
    };
    if !parent.is_dir() {
        anyhow::bail!(
            "{flag} {}: the folder {} does not exist; create it first",
            path.display(),
            parent.display()
        );
    }
    if path.is_dir() {
        anyhow::bail!("{flag} {}: is a folder; give a file name", path.display());
    }
    Ok(())
}
