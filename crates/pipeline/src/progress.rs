//! Progress of a long pipeline run, reported to the caller (which may draw a bar, log, or
//! ignore it); the pipeline itself never prints.

/// Receives the progress of a pipeline run. Every method has an empty default.
pub trait Progress {
    /// A stage starts (e.g. "odometry of lidar_a"), over `total` items (0 when unknown).
    fn start(&mut self, _stage: &str, _total: usize) {}
    /// `done` of `total` items of the current stage are done.
    fn advance(&mut self, _done: usize, _total: usize) {}
    /// The current stage finished after `seconds` of wall time.
    fn finish(&mut self, _stage: &str, _seconds: f64) {}
}

/// Progress that goes nowhere.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {}
