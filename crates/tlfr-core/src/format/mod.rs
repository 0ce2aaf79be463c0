//! Sample-buffer file formats: the authors' v1.3 (binary and text) and tlfr's native `.tlfr`.
//!
//! The format is chosen by the file's extension: `.bin` (v1.3 binary), `.txt` (v1.3 text),
//! `.tlfr` (native). v1.3 files have their header beside them as `NAME.header`.

pub mod native;
pub mod v13;
