//! The pipeline's errors: each stage's typed error, or a problem with the inputs as a whole.

use std::path::PathBuf;

/// Why a pipeline function could not produce its result.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A file could not be read, parsed or written (the error names it).
    #[error(transparent)]
    Io(#[from] lidarcal_io::IoError),
    /// A parameter is out of range (the error names it by its path in the config tree).
    #[error(transparent)]
    Param(#[from] lidarcal_core::ParamError),
    /// A lidar's name is not a word (it would become a path, see `lidarcal_core::name`).
    #[error(transparent)]
    Name(#[from] lidarcal_core::NameError),
    /// A config file is not valid TOML for its schema (unknown keys included).
    #[error("{}: not a valid {what}: {message}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// Which schema ("config", "simulation config").
        what: &'static str,
        /// The parser's message (it names the key and the line).
        message: String,
    },
    /// The two trajectories cannot be associated in time.
    #[error("associating {a} with {b}: {source}")]
    Sync {
        /// The first track.
        a: String,
        /// The second track.
        b: String,
        /// The cause.
        #[source]
        source: lidarcal_sync::SyncError,
    },
    /// A recording (bag, MCAP, db3) could not be read (the error names the file and place).
    #[error(transparent)]
    Bag(#[from] lidarcal_bag::BagError),
    /// The hand-eye stage found no estimate.
    #[error(transparent)]
    HandEye(#[from] lidarcal_handeye::HandEyeError),
    /// The odometry could not run over its source.
    #[error(transparent)]
    Odometry(#[from] lidarcal_odometry::SequenceError),
    /// An output would replace an input or another run's files, or leave its folder (the
    /// message says which and what to do).
    #[error("{0}")]
    Output(String),
    /// The inputs, though readable, cannot give a result (the message says why and what to
    /// do).
    #[error("{0}")]
    Input(String),
}

/// A `std::io::Error` on writing `path` as a [`PipelineError`].
pub(crate) fn write_error(path: &std::path::Path, source: std::io::Error) -> PipelineError {
    lidarcal_io::IoError::Write {
        path: path.to_path_buf(),
        source,
    }
    .into()
}
