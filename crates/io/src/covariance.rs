//! Motion covariance files (`--cov-a`, `--cov-b`, and what `lidarcal odometry` writes).
//!
//! One row per pose of the matching trajectory except the first:
//! `timestamp c11 c12 ... c66`, the 6x6 row-major covariance of the relative motion from the
//! previous pose to this one, order x y z rx ry rz (the ROS convention), perturbation on the
//! right in the local frame; `#` comments.

use crate::lines::{data_lines, invalid, parse_error, read_text};
use crate::IoError;
use lidarcal_core::trajectory::{is_plausible, MAX_MAGNITUDE};
use lidarcal_core::Mat6;
use std::path::Path;

/// A time-stamped motion covariance: the motion ending at `t_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedCovariance {
    /// End stamp of the motion [s].
    pub t_s: f64,
    /// Covariance (x y z rx ry rz, right perturbation).
    pub covariance: Mat6,
}

/// Largest accepted asymmetry, relative to the largest diagonal entry.
const SYMMETRY_TOL: f64 = 1e-6;
/// Most negative eigenvalue accepted, relative to the largest diagonal entry (entries printed
/// with 10 significant digits leave eigenvalues of about 1e-10 of it on either side of 0).
const PSD_TOL: f64 = 1e-8;

/// Read a covariance file, sorted by time.
pub fn read_covariances(path: &Path) -> Result<Vec<StampedCovariance>, IoError> {
    parse_covariances(path, &read_text(path)?)
}

/// Parse covariance text; `path` only names the source in messages.
pub fn parse_covariances(path: &Path, text: &str) -> Result<Vec<StampedCovariance>, IoError> {
    let mut out = Vec::new();
    for l in data_lines(path, text)? {
        if l.fields.len() != 37 {
            return Err(parse_error(path, l.line, format!("{} fields, expected 37: timestamp and the 36 entries of a row-major 6x6 covariance", l.fields.len())));
        }
        if l.fields.iter().any(|v| !v.is_finite()) {
            return Err(parse_error(
                path,
                l.line,
                "NaN or infinite covariance entry: expected finite numbers".into(),
            ));
        }
        let c = Mat6::from_row_slice(&l.fields[1..]);
        let scale = c.diagonal().amax().max(1e-300);
        if (c - c.transpose()).amax() > SYMMETRY_TOL * scale {
            return Err(parse_error(
                path,
                l.line,
                "covariance is not symmetric: expected a row-major symmetric 6x6 matrix".into(),
            ));
        }
        if c.diagonal().iter().any(|d| *d < 0.0) {
            return Err(parse_error(
                path,
                l.line,
                "negative variance on the diagonal".into(),
            ));
        }
        if !is_plausible(l.fields[0]) || !is_plausible(scale) {
            return Err(parse_error(
                path,
                l.line,
                format!("a stamp or variance beyond {MAX_MAGNITUDE:e}: expected seconds and squared metres or radians"),
            ));
        }
        // Positive semidefinite, up to rounding of the printed entries: a matrix with a
        // negative eigenvalue is no covariance (its "variance" along that direction is
        // negative) and would make every weight built from it meaningless.
        let least = ((c + c.transpose()) * 0.5).symmetric_eigenvalues().min();
        if least < -PSD_TOL * scale {
            return Err(parse_error(
                path,
                l.line,
                format!("covariance is not positive semidefinite (an eigenvalue of {least:.3e}, the largest variance {scale:.3e}): expected a covariance matrix"),
            ));
        }
        out.push(StampedCovariance {
            t_s: l.fields[0],
            covariance: (c + c.transpose()) * 0.5,
        });
    }
    if out.is_empty() {
        return Err(invalid(path, "no covariance rows"));
    }
    out.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(out)
}

/// Write a covariance file.
pub fn write_covariances(path: &Path, rows: &[StampedCovariance]) -> Result<(), IoError> {
    let mut s = String::from("# timestamp c11 c12 ... c66: 6x6 row-major covariance of the motion from the previous pose, order x y z rx ry rz, right perturbation\n");
    for r in rows {
        s.push_str(&format!("{:.9}", r.t_s));
        for i in 0..6 {
            for j in 0..6 {
                s.push_str(&format!(" {:.9e}", r.covariance[(i, j)]));
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|source| IoError::Write {
        path: path.to_path_buf(),
        source,
    })
}
