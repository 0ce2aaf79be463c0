//! Errors of scene loading and rendering.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while loading a scene or writing a render.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A scene, OBJ or texture file is malformed.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong, in words.
        message: String,
    },
    /// Neither a preset of that name nor a readable scene file exists.
    #[error("unknown scene `{0}`: not a preset ({1}) and not a file")]
    UnknownScene(String, String),
    /// A scene or option value is unusable.
    #[error("{0}")]
    Invalid(String),
    /// The sample-buffer writer failed.
    #[error(transparent)]
    Core(#[from] tlfr_core::Error),
}

/// Refuses a path that is not a regular file before it is opened: reading a directory fails
/// obscurely, and a FIFO or a device such as `/dev/zero` would block or never end.
pub fn ensure_regular_file(path: &Path) -> Result<(), RenderError> {
    let metadata = std::fs::metadata(path).map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let problem = if metadata.is_dir() {
        "is a directory"
    } else if !metadata.is_file() {
        "is not a regular file"
    } else {
        return Ok(());
    };
    Err(RenderError::Parse {
        path: path.to_path_buf(),
        message: problem.to_string(),
    })
}
