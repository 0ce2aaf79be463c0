//! Errors of scene loading and rendering.

use std::path::PathBuf;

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
