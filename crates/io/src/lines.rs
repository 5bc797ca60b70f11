//! Shared line splitting for the text formats: `#` comments, blank lines, fields separated by
//! spaces, tabs or commas.

use crate::IoError;
use std::path::{Path, PathBuf};

/// A data line: its 1-based number and its numeric fields.
pub struct DataLine {
    /// 1-based line number.
    pub line: usize,
    /// Parsed fields.
    pub fields: Vec<f64>,
}

/// Read a whole file as text.
pub fn read_text(path: &Path) -> Result<String, IoError> {
    std::fs::read(path)
        .map_err(|source| IoError::Open {
            path: path.to_path_buf(),
            source,
        })
        .map(|bytes| String::from_utf8_lossy(&bytes).into_owned())
}

/// Split `text` into numeric data lines. A first non-comment line that is not numeric is
/// taken as a header and skipped; any later non-numeric field is an error.
pub fn data_lines(path: &Path, text: &str) -> Result<Vec<DataLine>, IoError> {
    let mut out = Vec::new();
    let mut seen_data = false;
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with('%') {
            continue;
        }
        let parts: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .collect();
        let parsed: Result<Vec<f64>, _> = parts.iter().map(|s| s.parse::<f64>()).collect();
        match parsed {
            Ok(fields) => {
                seen_data = true;
                out.push(DataLine {
                    line: k + 1,
                    fields,
                });
            }
            Err(_) if !seen_data && out.is_empty() => continue, // header
            Err(_) => {
                let bad = parts
                    .iter()
                    .find(|s| s.parse::<f64>().is_err())
                    .copied()
                    .unwrap_or("");
                return Err(parse_error(path, k + 1, format!("'{bad}' is not a number")));
            }
        }
    }
    Ok(out)
}

/// Build a parse error.
pub fn parse_error(path: &Path, line: usize, message: String) -> IoError {
    IoError::Parse {
        path: PathBuf::from(path),
        line,
        message,
    }
}

/// Build an invalid-file error.
pub fn invalid(path: &Path, message: impl Into<String>) -> IoError {
    IoError::Invalid {
        path: PathBuf::from(path),
        message: message.into(),
    }
}
