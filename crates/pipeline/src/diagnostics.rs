//! What a pipeline function skipped, fixed or doubted, for the caller to show: warnings, each
//! with the number of items it concerns.

/// One warning.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Warning {
    /// How many items (poses, scans, points, pairs) it concerns; 1 for a single fact.
    pub count: usize,
    /// The sentence for the user (names the file or the track, says what was done).
    pub message: String,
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
        });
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

    /// The warnings.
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
