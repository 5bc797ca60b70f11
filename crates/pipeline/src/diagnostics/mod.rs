//! What a pipeline function skipped, fixed or doubted, for the caller to show: warnings and
//! notices, each a [`Kind`] with its data and the number of items it concerns.
//!
//! A *warning* asks something of the user or changes how far to trust the result: the
//! terminal shows it. A *notice* records what was done as a matter of course (poses
//! interpolated to the other's stamps, a pose at the recordings' edge skipped): it goes to
//! `log.txt` and the result files only. The words of every kind are in [`text`], one place.

mod kind;
mod text;

pub use kind::{Gap, Kind};

/// How much a [`Warning`] asks of the user.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Asks something of the user, or changes how far to trust the result.
    Warning,
    /// What was done as a matter of course (for the log).
    Notice,
}

/// One warning or notice.
#[derive(Clone, Debug, PartialEq)]
pub struct Warning {
    /// How many items (poses, scans, points, pairs) it concerns; 1 for a single fact.
    pub count: usize,
    /// What it says.
    pub kind: Kind,
    /// Where it arose, outermost first (`lidar_b against lidar_a`, `lidar 'front'`): the
    /// sentence is prefixed by each.
    pub scope: Vec<String>,
}

impl Warning {
    /// Warning or notice.
    pub fn level(&self) -> Level {
        self.kind.level()
    }

    /// The sentence for the user, its scopes first.
    pub fn message(&self) -> String {
        let mut out = String::new();
        for s in &self.scope {
            out.push_str(s);
            out.push_str(": ");
        }
        out.push_str(&self.kind.text(self.count));
        out
    }
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message())
    }
}

/// The warnings of a pipeline run, in the order they arose.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Diagnostics {
    /// The warnings and notices.
    pub warnings: Vec<Warning>,
}

impl Diagnostics {
    /// Add `kind` about `count` items.
    pub fn push(&mut self, count: usize, kind: Kind) {
        self.warnings.push(Warning {
            count,
            kind,
            scope: Vec::new(),
        });
    }

    /// Add `kind` about `count` items within `scope` (the lidar or the pair it concerns).
    pub fn push_in(&mut self, scope: String, count: usize, kind: Kind) {
        self.warnings.push(Warning {
            count,
            kind,
            scope: vec![scope],
        });
    }

    /// Pass on `w` (a stage's) within `scope` (the lidar or the pair it concerns).
    pub fn relay(&mut self, w: &Warning, scope: String) {
        let mut w = w.clone();
        w.scope.insert(0, scope);
        self.warnings.push(w);
    }

    /// The warnings, without the notices.
    pub fn warnings_only(&self) -> impl Iterator<Item = &Warning> {
        self.warnings.iter().filter(|w| w.level() == Level::Warning)
    }

    /// The notices.
    pub fn notices(&self) -> impl Iterator<Item = &Warning> {
        self.warnings.iter().filter(|w| w.level() == Level::Notice)
    }

    /// The kinds, in order (what tests match).
    pub fn kinds(&self) -> impl Iterator<Item = &Kind> {
        self.warnings.iter().map(|w| &w.kind)
    }

    /// Add a reader's report, a sentence each.
    pub fn extend_reports(&mut self, texts: impl IntoIterator<Item = String>) {
        for text in texts {
            self.push(1, Kind::Reader { text });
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
        let all: Vec<String> = self.warnings.iter().map(Warning::message).collect();
        format!(" ({what}: {})", all.join("; "))
    }
}
