//! One module per subcommand: parse arguments, call the pipeline, print.

pub mod calibrate;
pub mod demo;
pub mod evaluate;
pub mod handeye;
pub mod info;
pub mod odometry;
pub mod progress;
pub mod report;
pub mod simulate;
pub mod snapshot;

/// Print the pipeline's warnings to stderr (its notices go to the log and result files).
pub fn print_warnings(d: &lidarcal_pipeline::Diagnostics) {
    for w in d.warnings_only() {
        eprintln!("warning: {w}");
    }
}
