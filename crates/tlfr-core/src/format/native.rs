//! The native `.tlfr` format.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::sample::{Sample, SampleBuffer};
use std::path::{Path, PathBuf};

/// Reads a `.tlfr` file.
pub fn read(path: &Path) -> Result<SampleBuffer> {
    Err(Error::format(path, "native reading is not available yet"))
}

/// Writes a `.tlfr` file.
pub fn write(_buffer: &SampleBuffer, path: &Path) -> Result<()> {
    Err(Error::format(path, "native writing is not available yet"))
}

/// Streaming writer of a `.tlfr` file.
pub struct NativeWriter {
    path: PathBuf,
}

impl NativeWriter {
    /// Starts a file.
    pub fn create(
        path: &Path,
        _width: u32,
        _height: u32,
        _camera: &Camera,
        _channels: &[(&str, u32)],
    ) -> Result<Self> {
        Err(Error::format(path, "native writing is not available yet"))
    }

    /// Appends one sample.
    pub fn push(&mut self, _sample: &Sample, _extra: &[f32]) -> Result<()> {
        Err(Error::format(
            &self.path,
            "native writing is not available yet",
        ))
    }

    /// Completes the file.
    pub fn finish(self) -> Result<()> {
        Err(Error::format(
            &self.path,
            "native writing is not available yet",
        ))
    }
}
