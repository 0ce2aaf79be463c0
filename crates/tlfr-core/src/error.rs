//! The error type shared by every tlfr-core operation.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while reading, writing or processing sample buffers and images.
///
/// Every variant that concerns a file names it, so a message can be shown to a user as is.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused an operation on a file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A file's structure is wrong: bad magic, unknown version, malformed header, wrong size.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong, in words.
        message: String,
    },
    /// One sample of a file holds a value that cannot be right.
    #[error("{}: sample {index}: field `{field}` {problem}", path.display())]
    Sample {
        /// The file concerned.
        path: PathBuf,
        /// Index of the offending sample in storage order.
        index: u64,
        /// Name of the offending field, as the format names it.
        field: &'static str,
        /// What is wrong with the value, in words.
        problem: String,
    },
    /// An argument or an in-memory value is unusable; not tied to a file.
    #[error("{0}")]
    Invalid(String),
}

/// Result type of tlfr-core.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// Makes a structural error about `path`.
    pub fn format(path: &Path, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
