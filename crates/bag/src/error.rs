//! Errors of the bag readers: each names the file and the byte or message where it happened.

use std::path::PathBuf;

/// A message's bytes do not decode as its type says.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("byte {offset}: {message}")]
pub struct DecodeError {
    /// Byte offset in the message.
    pub offset: usize,
    /// What was wrong.
    pub message: String,
}

impl DecodeError {
    /// An error at `offset`.
    pub fn new(offset: usize, message: String) -> Self {
        Self { offset, message }
    }
}

/// A recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file or folder could not be opened or read.
    #[error("{}: cannot read: {source}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("{}: cannot write: {message}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// The file is not a recording lidarcal reads, or is damaged at a place.
    #[error("{}: {}{message}", path.display(), at.map(|b| format!("byte {b}: ")).unwrap_or_default())]
    Format {
        /// The file.
        path: PathBuf,
        /// Byte offset in the file, when known.
        at: Option<u64>,
        /// What is wrong and what to do.
        message: String,
    },
    /// The recording has no such topic.
    #[error("{}: no topic '{topic}'; its topics: {available}{}", path.display(), damage.as_ref().map_or(String::new(), |d| format!("; the recording is damaged ({d}), and the topic may have been lost there")))]
    NoTopic {
        /// The file.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics it has, with their types.
        available: String,
        /// Damage found reading the recording, where a topic's declaration may have been lost.
        damage: Option<String>,
    },
    /// A message does not decode.
    #[error("{}: topic '{topic}', message {index} ({msg_type}): {source}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its index on the topic (0-based).
        index: usize,
        /// Its type.
        msg_type: String,
        /// What was wrong.
        #[source]
        source: DecodeError,
    },
}

impl BagError {
    /// A format error at a byte of `path`.
    pub fn format(path: &std::path::Path, at: Option<u64>, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.to_path_buf(),
            at,
            message: message.into(),
        }
    }
}
