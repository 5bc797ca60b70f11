//! The error every stage's `Params::validate` returns, and the checks they share.
//!
//! Each stage owns its parameters (a `...Params` struct with `Default`, serde with unknown-key
//! refusal, and `validate`); the pipeline holds them in one tree, a section per stage. A
//! [`ParamError`] names the parameter by its path in that tree (`odometry.map_voxel_m`), never
//! by a command-line flag.

/// A parameter out of its range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ParamError {
    /// The parameter's path in the config tree, e.g. `odometry.map_voxel_m`.
    pub field: String,
    /// What is wrong and what is allowed ("must be positive, got -1").
    pub message: String,
}

impl ParamError {
    /// A parameter `field` (of the section `section`) out of range.
    pub fn new(section: &str, field: &str, message: impl Into<String>) -> Self {
        Self {
            field: if section.is_empty() {
                field.to_string()
            } else {
                format!("{section}.{field}")
            },
            message: message.into(),
        }
    }
}

/// `v` must be a finite positive number.
pub fn positive(section: &str, field: &str, v: f64) -> Result<(), ParamError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(
            section,
            field,
            format!("must be a positive number, got {v}"),
        ))
    }
}

/// `v` must be a finite number, zero or above.
pub fn non_negative(section: &str, field: &str, v: f64) -> Result<(), ParamError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ParamError::new(
            section,
            field,
            format!("must be a non-negative number, got {v}"),
        ))
    }
}

/// A number's range, `min ..= max`, both ends inclusive: what keeps a config from hanging a
/// run (a billion hypotheses) or from asking for nonsense (a negative voxel). Each stage
/// lists its bounds in one table that its `validate` checks and `--print-config` states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// The field's path inside its section (`consensus.hypotheses`).
    pub field: &'static str,
    /// Smallest value taken.
    pub min: f64,
    /// Largest value taken.
    pub max: f64,
}

/// A [`Bound`] (for the stages' tables).
pub const fn bound(field: &'static str, min: f64, max: f64) -> Bound {
    Bound { field, min, max }
}

impl std::fmt::Display for Bound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ..= {}", self.min, self.max)
    }
}

/// A bounded number of a parameter struct `T`: its [`Bound`] and how to read it (`None`: the
/// field is off or unset, as `0` means "off" for some).
pub struct Field<T> {
    /// The range.
    pub bound: Bound,
    /// The value, as a number.
    pub get: fn(&T) -> Option<f64>,
}

/// A [`Field`] (for the stages' tables).
pub const fn field<T>(
    name: &'static str,
    min: f64,
    max: f64,
    get: fn(&T) -> Option<f64>,
) -> Field<T> {
    Field {
        bound: bound(name, min, max),
        get,
    }
}

/// Check every field of `fields` on `params` (NaN is outside every bound).
pub fn check_fields<T>(section: &str, fields: &[Field<T>], params: &T) -> Result<(), ParamError> {
    for f in fields {
        if let Some(v) = (f.get)(params) {
            let b = f.bound;
            if !(v >= b.min && v <= b.max) {
                return Err(ParamError::new(
                    section,
                    b.field,
                    format!("must be within {b}, got {v}"),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_parameter_by_its_path() {
        let e = positive("odometry", "map_voxel_m", -1.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "odometry.map_voxel_m: must be a positive number, got -1"
        );
        assert!(positive("odometry", "map_voxel_m", f64::NAN).is_err());
        assert!(non_negative("pairs", "interval_s", 0.0).is_ok());
        assert!(non_negative("pairs", "interval_s", f64::INFINITY).is_err());
    }
}
