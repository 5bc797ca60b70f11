//! What a pipeline function skipped, fixed or doubted, for the caller to show: warnings and
//! notices, each with the number of items it concerns.
//!
//! A *warning* asks something of the user or changes how far to trust the result: the
//! terminal shows it. A *notice* records what was done as a matter of course (poses
//! interpolated to the other's stamps, a pose at the recordings' edge skipped): it goes to
//! `log.txt` and the result files only.

/// How much a [`Warning`] asks of the user.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Asks something of the user, or changes how far to trust the result.
    Warning,
    /// What was done as a matter of course (for the log).
    Notice,
}

/// One warning or notice.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Warning {
    /// How many items (poses, scans, points, pairs) it concerns; 1 for a single fact.
    pub count: usize,
    /// The sentence for the user (names the file or the track, says what was done).
    pub message: String,
    /// Warning or notice.
    pub level: Level,
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// The warnings of a pipeline run, in the order they arose.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Diagnostics {
    /// The warnings.
    pub warnings: Vec<Warning>,
}

impl Diagnostics {
    /// Add a warning about `count` items.
    pub fn warn(&mut self, count: usize, message: impl Into<String>) {
        self.warnings.push(Warning {
            count,
            message: message.into(),
            level: Level::Warning,
        });
    }

    /// Add a notice about `count` items (the log's, not the terminal's).
    pub fn notice(&mut self, count: usize, message: impl Into<String>) {
        self.warnings.push(Warning {
            count,
            message: message.into(),
            level: Level::Notice,
        });
    }

    /// Pass on `w` (a stage's) with its level, as `message` (it names the lidar or the pair).
    pub fn relay(&mut self, w: &Warning, message: String) {
        self.warnings.push(Warning {
            count: w.count,
            message,
            level: w.level,
        });
    }

    /// The warnings, without the notices.
    pub fn warnings_only(&self) -> impl Iterator<Item = &Warning> {
        self.warnings.iter().filter(|w| w.level == Level::Warning)
    }

    /// The notices.
    pub fn notices(&self) -> impl Iterator<Item = &Warning> {
        self.warnings.iter().filter(|w| w.level == Level::Notice)
    }

    /// Add single-fact warnings (a reader's report).
    pub fn extend_messages(&mut self, messages: impl IntoIterator<Item = String>) {
        for m in messages {
            self.warn(1, m);
        }
    }

    /// Append another run's warnings.
    pub fn append(&mut self, other: Diagnostics) {
        self.warnings.extend(other.warnings);
    }

    /// True when there is nothing to report.
    pub fn is_empty(&self) -> bool {
        self.warnings.is_empty()
    }

    /// The warnings and notices, in the order they arose.
    pub fn iter(&self) -> std::slice::Iter<'_, Warning> {
        self.warnings.iter()
    }

    /// The warnings as one clause for an error's message, ` (what: w1; w2)`; empty when there
    /// are none. What was skipped or fixed on the way is often why a run failed.
    pub fn as_clause(&self, what: &str) -> String {
        if self.warnings.is_empty() {
            return String::new();
        }
        let all: Vec<&str> = self.warnings.iter().map(|w| w.message.as_str()).collect();
        format!(" ({what}: {})", all.join("; "))
    }
}
