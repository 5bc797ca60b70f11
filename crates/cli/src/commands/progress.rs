//! The pipeline's progress as terminal bars and stage lines on stderr.

use indicatif::{ProgressBar, ProgressStyle};
use lidarcal_pipeline::Progress;

/// On a terminal: a bar per stage over items (scans), a spinner for the others, and a line
/// when a stage finishes. Otherwise (a log file, a pipe): a plain line when a stage starts and
/// when it finishes.
pub struct Bars {
    bar: Option<ProgressBar>,
    terminal: bool,
}

impl Bars {
    /// Bars on stderr.
    pub fn new() -> Self {
        use std::io::IsTerminal;
        Self {
            bar: None,
            terminal: std::io::stderr().is_terminal(),
        }
    }
}

impl Default for Bars {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress for Bars {
    fn start(&mut self, stage: &str, total: usize) {
        if !self.terminal {
            eprintln!("{stage} ...");
            return;
        }
        let bar = if total == 0 {
            let s = ProgressBar::new_spinner();
            s.set_message(stage.to_string());
            s.enable_steady_tick(std::time::Duration::from_millis(200));
            s
        } else {
            let bar = ProgressBar::new(total as u64);
            bar.set_style(
                ProgressStyle::with_template(
                    "{msg} {bar:40} {pos}/{len} scans {per_sec} eta {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.set_message(stage.to_string());
            bar
        };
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
