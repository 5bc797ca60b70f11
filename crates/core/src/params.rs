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
