//! The pipeline's progress as terminal bars and stage lines on stderr.

use indicatif::{ProgressBar, ProgressStyle};
use lidarcal_pipeline::Progress;

/// Bars for stages over items (scans), a line when a stage finishes.
pub struct Bars {
    bar: Option<ProgressBar>,
}

impl Bars {
    /// Bars on stderr.
    pub fn new() -> Self {
        Self { bar: None }
    }
}

impl Progress for Bars {
    fn start(&mut self, _stage: &str, total: usize) {
        if total == 0 {
            return;
        }
        let bar = ProgressBar::new(total as u64);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} scans {per_sec} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        self.bar = Some(bar);
    }

    fn advance(&mut self, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    }

    fn finish(&mut self, stage: &str, seconds: f64) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        eprintln!("{stage} in {seconds:.1} s");
    }
}
