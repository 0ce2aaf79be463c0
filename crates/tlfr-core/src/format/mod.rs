//! Sample-buffer file formats: the authors' v1.3 (binary and text) and tlfr's native `.tlfr`.
//!
//! The format is chosen by the file's extension: `.bin` (v1.3 binary), `.txt` (v1.3 text),
//! `.tlfr` (native). v1.3 files have their header beside them as `NAME.header`. Every reader
//! validates the whole file (structure, sizes and every sample) and never trusts a claimed
//! size before comparing it with the file's length. `docs/FORMAT.md` describes both formats.

pub mod native;
mod records;
pub mod v13;

use crate::error::{Error, Result};
use crate::sample::SampleBuffer;
use std::path::Path;

/// The file formats a sample buffer can be stored in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatKind {
    /// v1.3 with raw little-endian records (`.bin`).
    V13Binary,
    /// v1.3 with one comma-separated line per sample (`.txt`).
    V13Text,
    /// tlfr's native single-file format (`.tlfr`).
    Native,
}

impl FormatKind {
    /// The format implied by `path`'s extension (case-insensitive).
    pub fn from_path(path: &Path) -> Result<FormatKind> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        match ext.to_ascii_lowercase().as_str() {
            "bin" => Ok(FormatKind::V13Binary),
            "txt" => Ok(FormatKind::V13Text),
            "tlfr" => Ok(FormatKind::Native),
            _ => Err(Error::format(
                path,
                format!(
                    "unknown sample-buffer extension `{ext}`: expected .bin (v1.3 binary), \
                     .txt (v1.3 text) or .tlfr (tlfr native)"
                ),
            )),
        }
    }

    /// The format's human name.
    pub fn name(&self) -> &'static str {
        match self {
            FormatKind::V13Binary => "v1.3 binary",
            FormatKind::V13Text => "v1.3 text",
            FormatKind::Native => "tlfr native",
        }
    }
}

/// Reads and validates the sample buffer at `path`, in the format its extension names.
///
/// For v1.3 the header decides the encoding, so a `.bin` name with a text header still reads.
pub fn load(path: &Path) -> Result<SampleBuffer> {
    match FormatKind::from_path(path)? {
        FormatKind::V13Binary | FormatKind::V13Text => v13::read(path),
        FormatKind::Native => native::read(path),
    }
}

/// Writes `buffer` to `path` in the format its extension names.
pub fn save(buffer: &SampleBuffer, path: &Path) -> Result<()> {
    match FormatKind::from_path(path)? {
        FormatKind::V13Binary => v13::write(buffer, path, v13::Encoding::Binary),
        FormatKind::V13Text => v13::write(buffer, path, v13::Encoding::Text),
        FormatKind::Native => native::write(buffer, path),
    }
}
