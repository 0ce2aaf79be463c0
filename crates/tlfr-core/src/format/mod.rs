//! Sample-buffer file formats: the authors' v1.3 (binary and text) and tlfr's native `.tlfr`.
//!
//! The format is chosen by the file's extension: `.bin` (v1.3 binary), `.txt` (v1.3 text),
//! `.tlfr` (native). v1.3 files have their header beside them as `NAME.header`. Every reader
//! validates the whole file (structure, sizes and every sample) and never trusts a claimed
//! size before comparing it with the file's length. `docs/FORMAT.md` describes both formats.

pub mod native;
mod records;
pub mod tile_index;
pub mod v13;

use crate::error::{Error, Result};
use crate::sample::{channel_names, SampleBuffer};
use crate::shadow::{ShadowBuffer, SHADOW_SECTION};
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

/// [`load`], with the shadow light field of a `.tlfr` file that holds one (v1.3 holds none).
pub fn load_with_shadow(path: &Path) -> Result<(SampleBuffer, Option<ShadowBuffer>)> {
    match FormatKind::from_path(path)? {
        FormatKind::Native => native::read_with_shadow(path),
        FormatKind::V13Binary | FormatKind::V13Text => Ok((v13::read(path)?, None)),
    }
}

/// What a file of format `kind` could not hold of `buffer`, with its shadow light field
/// `shadow` and the sections `sections` of the file it came from (`camera` and `shadow` are
/// accounted for, and the spatial index, which the samples alone determine): one phrase per
/// lost item, empty when `kind` holds everything.
///
/// The native format holds everything but sections it does not know; v1.3 holds the core
/// fields, `z/w` and `a` (the channels `z_over_w` and `alpha`), the CoC coefficients and the
/// motion model, for the whole image the samples cover (no display window).
pub fn losses(
    buffer: &SampleBuffer,
    shadow: Option<&ShadowBuffer>,
    sections: &[String],
    kind: FormatKind,
) -> Vec<String> {
    let mut lost: Vec<String> = sections
        .iter()
        .filter(|name| {
            ![
                native::CAMERA_SECTION,
                SHADOW_SECTION,
                tile_index::INDEX_SECTION,
            ]
            .contains(&name.as_str())
        })
        .map(|name| format!("section `{name}`"))
        .collect();
    if kind == FormatKind::Native {
        return lost;
    }
    let camera = &buffer.camera;
    if let Some(w) = camera.display_window {
        lost.push(format!(
            "the display window ({}x{} of the {}x{} samples' image)",
            w.width, w.height, buffer.width, buffer.height
        ));
    }
    if camera.thin_lens.is_some() {
        lost.push("the thin lens".into());
    }
    if camera.pixel_to_camera.is_some() {
        lost.push("the pixel-to-camera transform".into());
    }
    if camera.shutter != [0.0, 1.0] {
        let [open, close] = camera.shutter;
        lost.push(format!("the shutter interval [{open}, {close}]"));
    }
    let kept = [channel_names::Z_OVER_W, channel_names::ALPHA];
    let channels: Vec<String> = buffer
        .channels
        .iter()
        .filter(|c| !(kept.contains(&c.name.as_str()) && c.components == 1))
        .map(|c| format!("`{}`", c.name))
        .collect();
    if !channels.is_empty() {
        let noun = if channels.len() == 1 {
            "channel"
        } else {
            "channels"
        };
        lost.push(format!("the {noun} {}", channels.join(", ")));
    }
    if shadow.is_some() {
        lost.push(format!(
            "the shadow light field (section `{SHADOW_SECTION}`)"
        ));
    }
    lost
}

/// Writes `buffer` to `path` in the format its extension names.
pub fn save(buffer: &SampleBuffer, path: &Path) -> Result<()> {
    match FormatKind::from_path(path)? {
        FormatKind::V13Binary => v13::write(buffer, path, v13::Encoding::Binary),
        FormatKind::V13Text => v13::write(buffer, path, v13::Encoding::Text),
        FormatKind::Native => native::write(buffer, path),
    }
}
