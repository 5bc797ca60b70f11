//! What a lidar may be called. A lidar's name becomes a URDF link, a tf frame id and the stem
//! of output files (`NAME.tum`, `NAME.urdf.xml`), so it is a word, never a path: a name like
//! `../x` or `/etc/x` would put an output outside its folder.

/// The rule, as messages state it.
pub const NAME_RULE: &str =
    "a lidar name is a non-empty word of ASCII letters, digits, '_' and '-' (a URDF link or tf frame id; no '/', '.', spaces or quotes)";

/// Longest name taken (file systems take 255 bytes for a file name, with room for a suffix).
pub const MAX_NAME_LEN: usize = 128;

/// Why a name is not a lidar name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("lidar name '{shown}' is refused: {why}; {NAME_RULE}")]
pub struct NameError {
    /// The name, with control characters escaped for the terminal.
    pub shown: String,
    /// What broke the rule.
    pub why: String,
}

/// `name` if it is a lidar name ([`NAME_RULE`]).
pub fn check_name(name: &str) -> Result<&str, NameError> {
    let refuse = |why: String| NameError {
        shown: name.escape_debug().to_string(),
        why,
    };
    if name.is_empty() {
        return Err(refuse("it is empty".into()));
    }
    if name.len() > MAX_NAME_LEN {
        return Err(refuse(format!(
            "it has {} bytes, more than {MAX_NAME_LEN}",
            name.len()
        )));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(refuse(format!("it holds {:?}", c)));
    }
    if name.starts_with('-') {
        return Err(refuse(
            "it starts with '-' (it would read as a flag)".into(),
        ));
    }
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_are_names() {
        for n in ["a", "lidar_a", "os1-64", "Velodyne2", "_x"] {
            assert_eq!(check_name(n), Ok(n));
        }
    }

    #[test]
    fn paths_and_odd_characters_are_not() {
        for n in [
            "",
            "..",
            ".",
            "../../victim",
            "/abs/x",
            "a/b",
            "a b",
            "a\"b",
            "a.b",
            "a\\b",
            "a\0b",
            "-rf",
            "é",
            "a\nb",
        ] {
            let e = check_name(n).unwrap_err();
            assert!(e.to_string().contains(NAME_RULE), "{e}");
        }
        assert!(check_name(&"x".repeat(MAX_NAME_LEN + 1)).is_err());
    }
}
